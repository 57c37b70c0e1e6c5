"""Write one evaluation episode as a rerun recording (``.rrd``, rerun-sdk pinned in pyproject).

One file and one recording id per episode, all on the ``step`` sequence timeline (step *t* is the
*t*-th action: the camera frame the policy saw before it, then the pose, speed and applied action
after it). Entities:

- ``camera``: the first-person frame (JPEG-compressed RGB, H×W).
- ``map/lanes``, ``map/sidewalks`` (static): lane centre lines of the town [m]; ``map/route`` and
  ``map/goal`` (static); ``map/ego`` (oriented footprint per step) and ``map/ego/trajectory``
  (static: the whole driven path); ``map/vehicles`` (oriented footprints) and ``map/pedestrians`` (points). The map
  is a 2-D view of the SUMO plane with y flipped (rerun's 2-D views have y pointing down).
- ``series/speed`` [m/s], ``series/steer`` [-1, 1], ``series/throttle``, ``series/brake`` [0, 1],
  ``series/command`` (0 follow, 1 left, 2 right, 3 straight): time series.
- ``events``: infractions (WARN) and the end of the episode (INFO on success, ERROR otherwise).
- ``episode``: a static text document with the outcome; the recording properties ``aco_bench`` hold
  run key, scenario, route, seed, weather, cause and the rerun version (``rerun_version``).

The file is written to a temporary name and renamed, so a half-written replay never exists.
"""

from __future__ import annotations

import json
import math
import os
import re
from pathlib import Path
from typing import Any

import numpy as np

from aco_bench.errors import ConfigError

RECORD_POLICIES = ("failed", "all", "none")
RECORD_ENV = "ACO_BENCH_RECORD"  # default record policy of evaluations (``aco-bench run --record``)
RERUN_VERSION = "0.41.0"  # the rerun-sdk version pinned in pyproject.toml (checked at write time)
APPLICATION_ID = "aco-bench"


def record_policy_from_env() -> str:
    """The record policy in ``$ACO_BENCH_RECORD`` (default ``failed``); a bad value is a ConfigError."""
    value = os.environ.get(RECORD_ENV, "failed").strip().lower() or "failed"
    if value not in RECORD_POLICIES:
        raise ConfigError(f"${RECORD_ENV}={value!r}: expected one of {', '.join(RECORD_POLICIES)}")
    return value


def set_record_policy(policy: str) -> None:
    """Set the default record policy of this process and its children (``$ACO_BENCH_RECORD``)."""
    value = policy.strip().lower()
    if value not in RECORD_POLICIES:
        raise ConfigError(f"--record {policy!r}: expected one of {', '.join(RECORD_POLICIES)}")
    os.environ[RECORD_ENV] = value


def episode_file(folder: str | os.PathLike[str], scenario: str, route_index: int, seed: int) -> Path:
    """Where the replay of (scenario, route, episode seed) lives inside a run's replay folder."""
    safe = re.sub(r"[^A-Za-z0-9_.-]+", "_", scenario)
    return Path(folder) / f"{safe}__route{int(route_index):02d}__seed{int(seed)}.rrd"


def _box(x: float, y: float, yaw: float, length: float, width: float) -> np.ndarray:
    """(5, 2) closed outline of an oriented footprint in map coordinates (y flipped)."""
    c, s = math.cos(yaw), math.sin(yaw)
    hl, hw = length / 2, width / 2
    pts = [(hl, hw), (hl, -hw), (-hl, -hw), (-hl, hw), (hl, hw)]
    return np.array([(x + c * a - s * b, -(y + s * a + c * b)) for a, b in pts], dtype=np.float32)


def _flip(pts: np.ndarray) -> np.ndarray:
    out = np.asarray(pts, dtype=np.float32)[:, :2].copy()
    out[:, 1] *= -1
    return out


class EpisodeRecorder:
    """Decides which episodes to record (``policy``: failed | all | none) and writes them into
    ``folder`` (one ``.rrd`` per episode, named by :func:`episode_file`)."""

    def __init__(self, folder: str | os.PathLike[str], policy: str | None = None, run_key: str | None = None):
        self.folder = Path(folder)
        self.policy = (policy or record_policy_from_env()).lower()
        if self.policy not in RECORD_POLICIES:
            raise ConfigError(f"record policy {self.policy!r}: expected one of {', '.join(RECORD_POLICIES)}")
        self.run_key = run_key or self.folder.name
        self.written: list[Path] = []

    @property
    def enabled(self) -> bool:
        return self.policy != "none"

    def wants(self, record: Any) -> bool:
        return self.policy == "all" or (self.policy == "failed" and not record.success)

    def maybe_write(self, env: Any, record: Any, trace: Any) -> Path | None:
        """Write ``record``'s replay if the policy asks for it; returns the path or None."""
        if trace is None or not self.wants(record):
            return None
        path = write_episode(episode_file(self.folder, record.scenario, record.route_index, record.seed),
                             env, record, trace, run_key=self.run_key)
        self.written.append(path)
        return path


def write_episode(path: str | os.PathLike[str], env: Any, record: Any, trace: Any, run_key: str = "") -> Path:
    """Write one episode (``record``: EpisodeRecord, ``trace``: StepTrace, ``env``: the env it ran in,
    still holding that episode's route) as a rerun recording at ``path``; returns ``path``."""
    import rerun as rr

    from aco_bench.utils.io import atomic_path

    if rr.__version__ != RERUN_VERSION:
        raise ConfigError(f"replays are written with rerun-sdk {RERUN_VERSION} (pinned in pyproject.toml); "
                          f"this environment has {rr.__version__}")
    path = Path(path)
    meta = {"run_key": run_key, "scenario": record.scenario, "route_index": record.route_index, "seed": record.seed,
            "weather": record.weather, "success": bool(record.success), "cause": record.cause,
            "route_completion": float(record.route_completion), "steps": int(record.steps),
            "infractions": json.dumps(record.infractions, sort_keys=True), "rerun_version": rr.__version__}
    with atomic_path(path) as tmp:
        rec = rr.RecordingStream(APPLICATION_ID, recording_id=f"{run_key}/{path.stem}")
        rec.save(tmp)
        rec.send_recording_name(f"{record.scenario} route {record.route_index} seed {record.seed}: {record.cause}")
        rec.send_property("aco_bench", rr.AnyValues(**meta))
        _log_static(rec, env, record)
        _log_steps(rec, trace)
        rec.flush()
        rec.disconnect()
    return path


def _log_static(rec: Any, env: Any, record: Any) -> None:
    import rerun as rr

    lines = [f"# {record.scenario}, route {record.route_index}, seed {record.seed}, weather {record.weather}",
             "", f"- outcome: **{'success' if record.success else 'failure'}** (cause `{record.cause}`)",
             f"- route completion: {100 * record.route_completion:.1f} %, {record.steps} steps, "
             f"{record.duration_s:.1f} s simulated, {record.distance_m:.1f} m driven",
             f"- infractions: {json.dumps(record.infractions, sort_keys=True)}"]
    if record.error:
        lines += ["", "```", record.error, "```"]
    rec.log("episode", rr.TextDocument("\n".join(lines), media_type="text/markdown"), static=True)
    network = getattr(env, "network", None)
    lanes = list(getattr(network, "lanes", []) or [])
    roads = [_flip(ln.shape) for ln in lanes if getattr(ln, "vehicles", True)]
    walks = [_flip(ln.shape) for ln in lanes if not getattr(ln, "vehicles", True)]
    if roads:
        rec.log("map/lanes", rr.LineStrips2D(roads, colors=[(150, 150, 150)], radii=0.3, draw_order=1.0), static=True)
    if walks:
        rec.log("map/sidewalks", rr.LineStrips2D(walks, colors=[(90, 140, 90)], radii=0.15, draw_order=0.5),
                static=True)
    route = getattr(env, "route", None)
    if route is not None and getattr(route, "points", None) is not None:
        rec.log("map/route", rr.LineStrips2D([_flip(route.points)], colors=[(60, 120, 255)], radii=0.6,
                                             draw_order=2.0), static=True)
        gx, gy = route.goal
        rec.log("map/goal", rr.Points2D([(gx, -gy)], colors=[(0, 200, 0)], radii=2.0, labels=["goal"],
                                        draw_order=3.0), static=True)


def _log_steps(rec: Any, trace: Any) -> None:
    import rerun as rr

    n = len(trace.poses)
    steps = np.arange(n)
    for t in range(n):
        rec.set_time("step", sequence=t)
        if t < len(trace.images):
            rec.log("camera", rr.Image(np.ascontiguousarray(trace.images[t])).compress(jpeg_quality=85))
        x, y, yaw = trace.poses[t]
        rec.log("map/ego", rr.LineStrips2D([_box(x, y, yaw, 4.5, 2.0)], colors=[(255, 60, 60)], radii=0.3,
                                           draw_order=5.0))
        actors = trace.actors[t] if t < len(trace.actors) else []
        cars = [a for a in actors if a[1] != "pedestrian"]
        peds = [a for a in actors if a[1] == "pedestrian"]
        rec.log("map/vehicles", rr.LineStrips2D([_box(a[2], a[3], a[4], a[5], a[6]) for a in cars],
                                                labels=[a[0] for a in cars], colors=[(230, 230, 60)], radii=0.2,
                                                draw_order=4.5))
        rec.log("map/pedestrians", rr.Points2D([(a[2], -a[3]) for a in peds], labels=[a[0] for a in peds],
                                               colors=[(200, 80, 255)], radii=0.5, draw_order=4.5))
    for t, text in trace.events:
        rec.set_time("step", sequence=max(int(t) - 1, 0))
        level = "WARN" if not text.startswith("end:") else ("INFO" if text == "end: success" else "ERROR")
        rec.log("events", rr.TextLog(text, level=level))
    if n == 0:
        return
    rec.log("map/ego/trajectory", rr.LineStrips2D([_flip(np.asarray(trace.poses))], colors=[(255, 140, 0)],
                                                  radii=0.25, draw_order=4.0), static=True)
    actions = np.asarray(trace.actions, dtype=np.float64).reshape(n, -1)
    series = {"speed": np.asarray(trace.speeds, dtype=np.float64), "steer": actions[:, 0],
              "throttle": actions[:, 1], "brake": actions[:, 2],
              "command": np.asarray(trace.commands[:n], dtype=np.float64)}
    for name, values in series.items():
        rec.log(f"series/{name}", rr.SeriesLines(names=name), static=True)
        rec.send_columns(f"series/{name}", indexes=[rr.TimeColumn("step", sequence=steps[: len(values)])],
                         columns=rr.Scalars.columns(scalars=values))
