"""The on-disk format of a demonstration set.

``<set>/index.json`` lists the complete episodes; ``<set>/episodes/ep_00012.h5`` holds one episode:

=========================  ===============  =============================================
dataset                    shape, dtype     meaning
=========================  ===============  =============================================
``image``                  (T, H, W, 3) u8  camera frames, chunked per frame, gzip level 1
``speed``                  (T,) f4          [m/s]
``command``                (T,) i1          :class:`~aco_bench.world.route.Command`
``action_clean``           (T, 3) f4        the clean expert action (steer, throttle, brake): the label
``action_executed``        (T, 3) f4        the noisy action that was executed
``noise_lateral``          (T,) bool        a lateral spike was active
``noise_longitudinal``     (T,) bool        a longitudinal perturbation was active
``ego_pose``               (T, 3) f4        x [m], y [m], yaw [rad] when the frame was taken
``state``                  (T, S) f4        the privileged state vector (STATE_FIELDS)
``infractions``            (T, K) bool      per-step infraction flags (INFRACTIONS order)
=========================  ===============  =============================================

Attributes: ``format``, ``scenario``, ``town``, ``weather``, ``seed``, ``route_index``, ``density``,
``expert_hash``, ``aco_bench_version``, ``renderer``, ``camera`` (JSON), ``cause``,
``route_completion``, ``transitions``. Frame *t* is the observation the expert acted on at step *t*.

Each episode is written under a temporary name and renamed when complete; ``index.json`` is
rewritten atomically after each episode, so a killed run leaves a valid, shorter set.
"""

from __future__ import annotations

import io
import json
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import h5py
import numpy as np

from aco_bench.errors import AcoBenchError
from aco_bench.utils.io import atomic_path, atomic_write_json

FORMAT = "aco-bench-demo/1"
REQUIRED = ("image", "speed", "command", "action_clean", "action_executed", "noise_lateral",
            "noise_longitudinal", "ego_pose", "state", "infractions")


class DatasetError(AcoBenchError):
    """A demonstration file or index is missing, corrupt or of another format."""


@dataclass(frozen=True)
class EpisodeEntry:
    """One line of ``index.json``."""

    file: str  # relative to the set folder
    seed: int
    route_index: int
    weather: str
    transitions: int
    cause: str
    route_completion: float


def episode_name(i: int) -> str:
    return f"episodes/ep_{i:05d}.h5"


def write_episode(path: Path, arrays: dict[str, np.ndarray], attrs: dict[str, Any]) -> None:
    """Write one episode atomically (temporary name + rename).

    The HDF5 file is built in memory and written with one plain file write: a full disk then fails
    in Python's ``write`` (cleanly, with nothing left behind), never inside libhdf5, whose half-closed
    file handles would otherwise crash the interpreter at exit.
    """
    T = len(arrays["speed"])
    buffer = io.BytesIO()
    with h5py.File(buffer, "w") as f:
        for name, arr in arrays.items():
            arr = np.asarray(arr)
            if len(arr) != T:
                raise ValueError(f"{name}: {len(arr)} rows, expected {T}")
            if name == "image":
                f.create_dataset(name, data=arr, chunks=(1, *arr.shape[1:]), compression="gzip",
                                 compression_opts=1, shuffle=True)
            else:
                f.create_dataset(name, data=arr)
        for key, value in {"format": FORMAT, "transitions": T, **attrs}.items():
            f.attrs[key] = value if not isinstance(value, (dict, list)) else json.dumps(value)
    with atomic_path(path) as tmp:
        with open(tmp, "wb") as out:
            out.write(buffer.getbuffer())


def check_episode(path: Path) -> int:
    """Open an episode file and check its structure; returns its transition count.

    Raises DatasetError naming the file if it cannot be read, is of another format, lacks a
    dataset, or has datasets of different lengths.
    """
    try:
        with h5py.File(path, "r") as f:
            if f.attrs.get("format") != FORMAT:
                raise DatasetError(f"{path}: not an aco-bench demonstration (format {f.attrs.get('format')!r})")
            missing = [k for k in REQUIRED if k not in f]
            if missing:
                raise DatasetError(f"{path}: missing datasets {missing}")
            lengths = {k: f[k].shape[0] for k in REQUIRED}
            if len(set(lengths.values())) != 1 or lengths["speed"] != int(f.attrs["transitions"]):
                raise DatasetError(f"{path}: inconsistent dataset lengths {lengths}")
            return int(lengths["speed"])
    except DatasetError:
        raise
    except (OSError, KeyError, ValueError) as exc:
        raise DatasetError(f"{path}: corrupt or unreadable HDF5 file ({exc})") from exc


def read_index(folder: Path) -> tuple[dict[str, Any], list[EpisodeEntry]]:
    """The set's metadata and episode entries (empty if there is no index yet)."""
    path = folder / "index.json"
    if not path.is_file():
        return {}, []
    try:
        data = json.loads(path.read_text())
        return data["meta"], [EpisodeEntry(**e) for e in data["episodes"]]
    except (ValueError, KeyError, TypeError) as exc:
        raise DatasetError(f"{path}: corrupt index ({exc})") from exc


def write_index(folder: Path, meta: dict[str, Any], episodes: list[EpisodeEntry]) -> None:
    atomic_write_json(folder / "index.json", {
        "meta": meta, "episodes": [asdict(e) for e in episodes],
        "transitions": int(sum(e.transitions for e in episodes)),
    })
