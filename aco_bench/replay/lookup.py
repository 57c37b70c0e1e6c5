"""Find a run's replays: ``aco-bench replay RUN [--episode N]`` resolves the run (key or unique key
prefix) in the results store and maps an episode index to its ``.rrd`` under ``RUN_DIR/replays/KEY``."""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from aco_bench.errors import ConfigError
from aco_bench.replay.record import episode_file
from aco_bench.results.store import ResultsStore


@dataclass(frozen=True)
class EpisodeReplay:
    """One stored episode and where its recording is (``exists``: whether it was recorded)."""

    index: int
    episode: dict[str, Any]
    path: Path

    @property
    def exists(self) -> bool:
        return self.path.is_file()


def resolve_run(store: ResultsStore, run: str) -> dict[str, Any]:
    """The run whose key is ``run`` or starts with it (unique); ConfigError otherwise."""
    exact = store.run(run)
    if exact is not None:
        return exact
    matches = [r for r in store.runs() if r["run_key"].startswith(run)]
    if not matches:
        raise ConfigError(f"no run '{run}' in the results store {store.path} (see `aco-bench results`)")
    if len(matches) > 1:
        raise ConfigError(f"run prefix '{run}' is ambiguous: {', '.join(r['run_key'] for r in matches)}")
    return matches[0]


def run_replays(store: ResultsStore, run_dir: str | os.PathLike[str], run_key: str) -> list[EpisodeReplay]:
    """Every stored episode of ``run_key`` with its replay path."""
    folder = Path(run_dir) / "replays" / run_key
    return [EpisodeReplay(e["idx"], e, episode_file(folder, e["scenario"] or "", e["route_index"] or 0,
                                                    e["seed"] or 0))
            for e in store.episodes(run_key)]


def episode_replay(store: ResultsStore, run_dir: str | os.PathLike[str], run_key: str, index: int) -> EpisodeReplay:
    """The recording of episode ``index``; refuses a succeeded episode that was not recorded."""
    eps = run_replays(store, run_dir, run_key)
    by_index = {e.index: e for e in eps}
    if index not in by_index:
        raise ConfigError(f"run {run_key} has no episode {index}; it has episodes "
                          f"{', '.join(str(i) for i in sorted(by_index)) or '(none)'}")
    ep = by_index[index]
    if not ep.exists:
        if ep.episode["success"]:
            raise ConfigError(f"episode {index} of run {run_key} succeeded and was not recorded (only failed "
                              "episodes are recorded by default); rerun it with `aco-bench run ... --record all`")
        raise ConfigError(f"episode {index} of run {run_key} failed but has no recording at {ep.path} (the run "
                          "predates replays, or the file was removed); rerun it to record it")
    return ep
