"""Frame corpora and labelled frame-pair sets: the seam between "where frames come from" and pretraining.

A *pair source* yields :class:`FramePair` items: an RGB frame ``(H, W, 3)`` uint8, the frame
``pair_dt`` seconds later (for optical flow), which sequence (drive / video) it came from, and —
for labelled sets only — the ground-truth steering in [-1, 1] (positive = right, CARLA's sign).

Two roles:

- ``corpus``: unlabelled frames sampled at ``sample_hz`` (1 Hz) for contrastive pretraining.
  Sources with a hidden ground truth (``synthetic``, ``sim``) may set ``steer``; it is stored apart
  (``hidden_steer.npy``) and read only to report the pseudo-label error, never by pretraining.
- ``labelled``: consecutive pairs at the simulator rate (10 Hz) with ``steer``, to train the inverse
  dynamics model (the paper's NuScenes role) and to run the kNN monitor / t-SNE probe.

Implemented here: ``DIR`` (videos that opencv reads, sampled at 1 fps, or image sequences).
``synthetic`` lives in :mod:`aco_bench.pretrain.synthetic`. ``sim`` is looked up as
``aco_bench.world.corpus.sim_pair_source`` (see :func:`sim_source`), which the world/expert provides.
"""

from __future__ import annotations

import importlib
import json
import os
import shutil
import uuid
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Iterator, Literal, Protocol, runtime_checkable

import cv2
import numpy as np
from tqdm.auto import tqdm

from aco_bench.errors import AcoBenchError, ConfigError
from aco_bench.utils.io import atomic_write_json, content_hash

Size = tuple[int, int]
"""(height, width) in pixels."""
Role = Literal["corpus", "labelled", "probe"]
"""``probe``: a held-out labelled set (different drives) for the t-SNE figure."""

VIDEO_EXTS = frozenset({".mp4", ".avi", ".mov", ".mkv", ".webm", ".m4v", ".mpg", ".mpeg", ".wmv", ".flv", ".ts"})
IMAGE_EXTS = frozenset({".jpg", ".jpeg", ".png", ".bmp", ".webp", ".tif", ".tiff"})
_FORMAT = "aco-bench-pairs/1"


@dataclass(frozen=True)
class FramePair:
    """One corpus sample: ``frame`` and ``next_frame`` (``(H, W, 3)`` uint8 RGB, ``pair_dt`` s apart)."""

    frame: np.ndarray
    next_frame: np.ndarray
    sequence: int  # drive / video index, for held-out splits by sequence
    time_s: float  # time of ``frame`` within its sequence [s]
    steer: float | None = None  # ground truth steering in [-1, 1] (right positive), if known


@runtime_checkable
class PairSource(Protocol):
    """Anything that yields frame pairs resized to a given size (see the module docstring)."""

    kind: str  # "synthetic" | "dir" | "sim" | ...

    def identity(self) -> dict[str, Any]:
        """JSON-like description that changes whenever the yielded frames would (for the content hash)."""
        ...

    def approx_len(self) -> int | None:
        """Expected number of pairs (for progress bars), or None."""
        ...

    def pairs(self, size: Size) -> Iterator[FramePair]:
        """Yield every pair, frames resized (centre-cropped to the aspect, then area-resized) to ``size``."""
        ...


def drive_schedule(kind: str, role: str, n_drives: int, seconds: float, sample_hz: float, pair_dt: float,
                   sim_hz: float) -> tuple[int, int]:
    """Check the arguments of a simulated drive source; returns ``(gap, period)`` in sim steps:
    the flow partner is ``gap`` steps later, and a pair is taken every ``period`` steps (1 except
    for the corpus, which is sampled at ``sample_hz``)."""
    if role not in ("corpus", "labelled", "probe"):
        raise ConfigError(f"unknown role {role!r}; known: corpus, labelled, probe")
    if n_drives < 1 or seconds <= 0:
        raise ConfigError(f"{kind} corpus: n_drives >= 1 and seconds > 0 are needed")
    steps = pair_dt * sim_hz
    if abs(steps - round(steps)) > 1e-6 or round(steps) < 1:
        raise ConfigError(f"{kind} corpus: pair_dt must be a multiple of {1 / sim_hz} s, got {pair_dt}")
    return int(round(steps)), 1 if role != "corpus" else max(1, int(round(sim_hz / sample_hz)))


def fit_frame(rgb: np.ndarray, size: Size) -> np.ndarray:
    """Centre-crop ``rgb`` (H, W, 3) to the aspect of ``size`` = (h, w), then area-resize; uint8 out."""
    h, w = size
    H, W = rgb.shape[:2]
    target = w / h
    if W / H > target:  # too wide: crop columns
        new_w = max(1, round(H * target))
        x0 = (W - new_w) // 2
        rgb = rgb[:, x0 : x0 + new_w]
    elif W / H < target:
        new_h = max(1, round(W / target))
        y0 = (H - new_h) // 2
        rgb = rgb[y0 : y0 + new_h]
    if rgb.shape[:2] != (h, w):
        interp = cv2.INTER_AREA if rgb.shape[0] >= h else cv2.INTER_LINEAR
        rgb = cv2.resize(rgb, (w, h), interpolation=interp)
    return np.ascontiguousarray(rgb, dtype=np.uint8)


# --------------------------------------------------------------------------------------------------
# DIR: real driving videos or image sequences
# --------------------------------------------------------------------------------------------------


class DirCorpus:
    """A folder of driving videos (any format opencv reads) and/or image sequences.

    Videos are sampled at ``sample_hz`` (1 fps); each sample is paired with the frame ``pair_dt``
    seconds later (at least one frame later). Every folder that holds images is one sequence, its
    images sorted by name and taken to be consecutive frames at ``image_fps``. Nothing is labelled.
    """

    kind = "dir"

    def __init__(self, root: str | os.PathLike[str], sample_hz: float = 1.0, pair_dt: float = 0.1, image_fps: float = 10.0) -> None:
        self.root = Path(root).expanduser().resolve()
        if not self.root.is_dir():
            raise ConfigError(f"corpus folder {root} does not exist (give a folder of driving videos or images)")
        if sample_hz <= 0 or pair_dt <= 0 or image_fps <= 0:
            raise ConfigError("sample_hz, pair_dt and image_fps must be positive")
        self.sample_hz, self.pair_dt, self.image_fps = float(sample_hz), float(pair_dt), float(image_fps)
        files = sorted(p for p in self.root.rglob("*") if p.is_file() and not p.name.startswith("."))
        self.videos = [p for p in files if p.suffix.lower() in VIDEO_EXTS]
        by_folder: dict[Path, list[Path]] = {}
        for p in files:
            if p.suffix.lower() in IMAGE_EXTS:
                by_folder.setdefault(p.parent, []).append(p)
        self.image_sequences = [sorted(v) for _, v in sorted(by_folder.items())]
        if not self.videos and not self.image_sequences:
            raise ConfigError(
                f"corpus folder {self.root} holds no videos ({', '.join(sorted(VIDEO_EXTS))}) "
                f"or images ({', '.join(sorted(IMAGE_EXTS))})"
            )

    def identity(self) -> dict[str, Any]:
        listing = []
        for p in self.videos + [q for seq in self.image_sequences for q in seq]:
            st = p.stat()
            listing.append([str(p.relative_to(self.root)), st.st_size, st.st_mtime_ns])
        return {
            "kind": self.kind,
            "root": str(self.root),
            "files": content_hash(listing),
            "n_files": len(listing),
            "sample_hz": self.sample_hz,
            "pair_dt": self.pair_dt,
            "image_fps": self.image_fps,
        }

    def approx_len(self) -> int | None:
        n = 0
        for v in self.videos:
            cap = cv2.VideoCapture(str(v))
            fps = cap.get(cv2.CAP_PROP_FPS) or 0.0
            count = cap.get(cv2.CAP_PROP_FRAME_COUNT) or 0.0
            cap.release()
            if fps > 0 and count > 0:
                n += int(count / fps * self.sample_hz) + 1
        for seq in self.image_sequences:
            n += len(seq) // max(1, round(self.image_fps / self.sample_hz)) + 1
        return n or None

    def pairs(self, size: Size) -> Iterator[FramePair]:
        seq = 0
        for video in self.videos:
            yield from self._video_pairs(video, seq, size)
            seq += 1
        for images in self.image_sequences:
            yield from self._image_pairs(images, seq, size)
            seq += 1

    def _video_pairs(self, path: Path, seq: int, size: Size) -> Iterator[FramePair]:
        cap = cv2.VideoCapture(str(path))
        if not cap.isOpened():
            raise AcoBenchError(f"opencv cannot open video {path}")
        try:
            fps = cap.get(cv2.CAP_PROP_FPS)
            if not fps or fps <= 0 or fps > 1000:
                raise AcoBenchError(f"video {path} reports no usable frame rate ({fps})")
            gap = max(1, round(self.pair_dt * fps))
            period = fps / self.sample_hz  # frames between samples (may be fractional)
            k, index, next_sample = 0, 0, 0
            pending: tuple[int, float, np.ndarray] | None = None  # (frame index, time [s], frame)
            while cap.grab():
                need_next = pending is not None and index == pending[0] + gap
                need_sample = index == next_sample
                if need_next or need_sample:
                    ok, bgr = cap.retrieve()
                    if not ok:
                        break
                    rgb = fit_frame(cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB), size)
                    if need_next and pending is not None:
                        yield FramePair(pending[2], rgb, seq, pending[1])
                        pending = None
                    if need_sample:
                        pending = (index, index / fps, rgb)
                        k += 1
                        next_sample = round(k * period)
                index += 1
        finally:
            cap.release()

    def _image_pairs(self, images: list[Path], seq: int, size: Size) -> Iterator[FramePair]:
        step = max(1, round(self.image_fps / self.sample_hz))
        gap = max(1, round(self.pair_dt * self.image_fps))
        for i in range(0, len(images) - gap, step):
            a, b = (cv2.imread(str(images[j]), cv2.IMREAD_COLOR) for j in (i, i + gap))
            if a is None or b is None:
                raise AcoBenchError(f"opencv cannot read image {images[i] if a is None else images[i + gap]}")
            yield FramePair(
                fit_frame(cv2.cvtColor(a, cv2.COLOR_BGR2RGB), size),
                fit_frame(cv2.cvtColor(b, cv2.COLOR_BGR2RGB), size),
                seq,
                i / self.image_fps,
            )


# --------------------------------------------------------------------------------------------------
# sim: provided by the world + expert
# --------------------------------------------------------------------------------------------------

SIM_MODULE = "aco_bench.world.corpus"
SIM_FUNCTION = "sim_pair_source"


def sim_source(role: Role, *, n_drives: int, seconds: float, seed: int, sample_hz: float, pair_dt: float) -> PairSource:
    """The simulator's frames: ``aco_bench.world.corpus.sim_pair_source(role, n_drives=, seconds=,
    seed=, sample_hz=, pair_dt=) -> PairSource``, provided by the world/expert.

    Contract for that function: ``role='corpus'`` drives the expert through generated towns (never
    the test town) under all weathers plus randomised colours and yields one pair per 1/sample_hz s
    (``steer`` = the expert's steering, kept hidden from pretraining); ``role='labelled'`` and
    ``'probe'`` yield every consecutive 10 Hz pair with ``steer`` (drives seeded apart from the corpus).
    """
    try:
        module = importlib.import_module(SIM_MODULE)
        factory = getattr(module, SIM_FUNCTION)
    except (ImportError, AttributeError):
        raise AcoBenchError(
            "the sim corpus needs the simulated world and the expert driver "
            f"({SIM_MODULE}.{SIM_FUNCTION}), which are not available yet; "
            "use --corpus synthetic (procedural roads) or --corpus DIR (a folder of driving videos/images)"
        ) from None
    return factory(role, n_drives=n_drives, seconds=seconds, seed=seed, sample_hz=sample_hz, pair_dt=pair_dt)


# --------------------------------------------------------------------------------------------------
# Materialised pairs: frames decoded once into memory-mapped arrays, keyed by content hash
# --------------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class PairArrays:
    """Pairs decoded to ``(N, H, W, 3)`` uint8 memory maps. ``steer`` is set for labelled sets only;
    a corpus's hidden ground truth stays on disk (:meth:`hidden_steer`)."""

    frames: np.ndarray
    next_frames: np.ndarray
    sequence: np.ndarray  # (N,) int32
    time_s: np.ndarray  # (N,) float32 [s]
    steer: np.ndarray | None  # (N,) float32 in [-1, 1], labelled sets only
    directory: Path
    key: str  # content hash of (source identity, size, role)

    def __len__(self) -> int:
        return int(self.frames.shape[0])

    def hidden_steer(self) -> np.ndarray | None:
        """The corpus's ground truth (synthetic/sim only), for reporting the pseudo-label error."""
        p = self.directory / "hidden_steer.npy"
        return np.load(p) if p.is_file() else None


def pairs_key(source: PairSource, size: Size, role: Role) -> str:
    return content_hash({"format": _FORMAT, "source": source.identity(), "size": list(size), "role": role})


def materialise(source: PairSource, size: Size, cache_dir: Path, role: Role, progress: bool = True) -> PairArrays:
    """Decode every pair of ``source`` once into ``cache_dir/<role>-<key>/`` (reused when present).

    Written into a temporary folder that is renamed into place when complete, so an interrupted
    run never leaves a folder a later run would trust.
    """
    key = pairs_key(source, size, role)
    final = Path(cache_dir) / f"{role}-{key}"
    if not (final / "meta.json").is_file():
        tmp = Path(cache_dir) / f".{role}-{key}.{uuid.uuid4().hex[:8]}.tmp"
        tmp.mkdir(parents=True)
        try:
            _write_pairs(source, size, tmp, role, progress)
            try:
                os.rename(tmp, final)
            except OSError:  # another process finished first
                if not (final / "meta.json").is_file():
                    raise
        finally:
            if tmp.exists():
                shutil.rmtree(tmp, ignore_errors=True)
    return open_pairs(final)


def _write_pairs(source: PairSource, size: Size, out: Path, role: Role, progress: bool) -> None:
    h, w = size
    n = 0
    seqs, times, steers = [], [], []
    with open(out / "frames.u8", "wb") as f_a, open(out / "next_frames.u8", "wb") as f_b:
        bar = tqdm(source.pairs(size), total=source.approx_len(), desc=f"decoding {role} frames", unit="pair", disable=not progress)
        for pair in bar:
            for arr, fh in ((pair.frame, f_a), (pair.next_frame, f_b)):
                if arr.shape != (h, w, 3) or arr.dtype != np.uint8:
                    raise AcoBenchError(f"{source.kind} source yielded a frame of {arr.shape} {arr.dtype}; expected ({h}, {w}, 3) uint8")
                fh.write(arr.tobytes())
            seqs.append(pair.sequence)
            times.append(pair.time_s)
            steers.append(np.nan if pair.steer is None else pair.steer)
            n += 1
    if n == 0:
        raise AcoBenchError(f"the {source.kind} source yielded no frame pairs")
    steer = np.asarray(steers, np.float32)
    np.save(out / "sequence.npy", np.asarray(seqs, np.int32))
    np.save(out / "time_s.npy", np.asarray(times, np.float32))
    has_steer = bool(np.isfinite(steer).all())
    if role == "corpus":
        if has_steer:
            np.save(out / "hidden_steer.npy", steer)
    elif not has_steer:
        raise AcoBenchError(f"a {role} set needs ground-truth steering on every pair; the {source.kind} source has none")
    else:
        np.save(out / "steer.npy", steer)
    meta = {"format": _FORMAT, "n": n, "height": h, "width": w, "role": role, "source": source.identity()}
    atomic_write_json(out / "meta.json", meta)


def open_pairs(directory: Path) -> PairArrays:
    """Open a materialised folder read-only."""
    meta = json.loads((directory / "meta.json").read_text())
    shape = (meta["n"], meta["height"], meta["width"], 3)
    frames = np.memmap(directory / "frames.u8", np.uint8, "r", shape=shape)
    nxt = np.memmap(directory / "next_frames.u8", np.uint8, "r", shape=shape)
    steer_path = directory / "steer.npy"
    return PairArrays(
        frames,
        nxt,
        np.load(directory / "sequence.npy"),
        np.load(directory / "time_s.npy"),
        np.load(steer_path) if steer_path.is_file() else None,
        directory,
        directory.name.split("-", 1)[-1],
    )
