"""Drive a suite's routes with any policy and return one record per episode.

A policy is anything with ``predict(obs) -> action`` (the expert, a CILRS policy, an SB3 model
wrapped by :class:`SB3Policy`); if it has ``reset(seed)`` it is called before each episode. An
episode that crashes the simulator or the policy is recorded as failed with its error — never
silently re-run.
"""

from __future__ import annotations

import os
import time
import traceback
from dataclasses import asdict, dataclass, field
from typing import Any, Callable, Iterable, Protocol

import numpy as np

from aco_bench.world.env import TownEnv
from aco_bench.world.scenario import INFRACTIONS


class Policy(Protocol):
    def predict(self, obs: dict) -> np.ndarray: ...


@dataclass(frozen=True)
class EpisodeRecord:
    """The outcome of one evaluation episode."""

    scenario: str
    route_index: int
    weather: str
    seed: int
    success: bool
    route_completion: float  # [0, 1]
    cause: str  # success / timeout / an infraction / "error"
    infractions: dict[str, int]
    at_fault_collisions: int
    distance_m: float  # driven
    duration_s: float  # simulated
    steps: int
    wall_s: float
    error: str | None = None

    def as_dict(self) -> dict[str, Any]:
        return asdict(self)


@dataclass
class StepTrace:
    """Per-step data of one episode, for replays (filled when ``trace=True``)."""

    images: list[np.ndarray] = field(default_factory=list)
    poses: list[tuple[float, float, float]] = field(default_factory=list)
    speeds: list[float] = field(default_factory=list)
    actions: list[np.ndarray] = field(default_factory=list)
    commands: list[int] = field(default_factory=list)
    events: list[tuple[int, str]] = field(default_factory=list)  # (step, text)
    actors: list[list[tuple[str, str, float, float, float, float, float]]] = field(default_factory=list)


def run_episode(env: TownEnv, policy: Policy, seed: int, route: int, weather: str | None = None,
                trace: bool = False) -> tuple[EpisodeRecord, StepTrace | None]:
    """Drive one episode to its end; exceptions become a failed record with the error text."""
    t0 = time.perf_counter()
    tr = StepTrace() if trace else None
    steps, distance, info = 0, 0.0, {}
    weather_name = weather or ""
    try:
        options: dict[str, Any] = {"route": route}
        if weather is not None:
            options["weather"] = weather
        obs, info0 = env.reset(seed=seed, options=options)
        weather_name = info0["weather"]
        if hasattr(policy, "reset"):
            policy.reset(seed)  # type: ignore[attr-defined]
        last = (env.ego.x, env.ego.y)
        while True:
            action = policy.predict(obs)
            if tr is not None:
                if "image" in obs:
                    tr.images.append(obs["image"])
                tr.commands.append(int(obs["command"]))
            obs, _, term, trunc, info = env.step(action)
            steps += 1
            distance += float(np.hypot(env.ego.x - last[0], env.ego.y - last[1]))
            last = (env.ego.x, env.ego.y)
            if tr is not None:
                tr.poses.append(info["ego_pose"])
                tr.speeds.append(info["speed"])
                tr.actions.append(info["applied_action"])
                tr.actors.append([(a.actor_id, a.kind, a.x, a.y, a.yaw, a.length, a.width) for a in env.actors])
                for name in INFRACTIONS:
                    if info[name]:
                        tr.events.append((steps, name))
                if info["cause"]:
                    tr.events.append((steps, f"end: {info['cause']}"))
            if term or trunc:
                break
    except Exception as exc:  # recorded, never swallowed: the episode counts as failed
        return EpisodeRecord(env.scenario.name, route, weather_name, seed, False,
                             float(info.get("route_completion", 0.0)), "error",
                             dict(info.get("infractions", {n: 0 for n in INFRACTIONS})),
                             int(info.get("at_fault_collisions", 0)), distance, float(info.get("time_s", 0.0)),
                             steps, time.perf_counter() - t0,
                             f"{type(exc).__name__}: {exc}\n{traceback.format_exc(limit=3)}"), tr
    return EpisodeRecord(env.scenario.name, route, weather_name, seed, bool(info["success"]),
                         float(info["route_completion"]), str(info["cause"]), dict(info["infractions"]),
                         int(info["at_fault_collisions"]), distance, float(info["time_s"]), steps,
                         time.perf_counter() - t0), tr


def evaluate_suite(env: TownEnv, policy: Policy, seed: int, routes: Iterable[int] | None = None,
                   weathers: list[str] | None = None, progress: Callable[[EpisodeRecord], None] | None = None,
                   record_to: str | os.PathLike[str] | None = None, record: str | None = None
                   ) -> list[EpisodeRecord]:
    """Drive ``routes`` (default: all of the suite) once each; route *k* gets weather ``k mod len``
    of ``weathers`` (default: the scenario's split) and episode seed ``seed * 1000 + k``.

    With ``record_to`` (a folder, e.g. ``RUN_DIR/replays/RUN_KEY``), episodes are written there as
    rerun recordings (:mod:`aco_bench.replay`): ``record`` = ``failed`` (default, or
    ``$ACO_BENCH_RECORD``) | ``all`` | ``none``."""
    recorder = None
    if record_to is not None:
        from aco_bench.replay.record import EpisodeRecorder

        recorder = EpisodeRecorder(record_to, record)
    weathers = weathers or env.weathers
    out = []
    for k in (routes if routes is not None else range(len(env.route_specs))):
        rec, trace = run_episode(env, policy, seed * 1000 + k, k, weathers[k % len(weathers)],
                                 trace=recorder is not None and recorder.enabled)
        if recorder is not None:
            recorder.maybe_write(env, rec, trace)
        out.append(rec)
        if progress is not None:
            progress(rec)
    return out
