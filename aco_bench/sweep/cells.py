"""Sweep cells: one (task, encoder, IL fraction, seed, profile, freeze, scenario) job each."""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass
from typing import Any, Iterable

from aco_bench.errors import ConfigError
from aco_bench.results.store import ResultsStore

TASKS = ("il", "rl")


@dataclass(frozen=True)
class Cell:
    """One job of a sweep; ``il_fraction`` is None for RL."""

    task: str
    encoder: str
    il_fraction: float | None
    seed: int
    profile: str
    freeze: bool = False
    scenario: str | None = None  # IL demonstration scenario (None: the profile's)

    def label(self) -> str:
        frac = f" fraction {self.il_fraction:g}" if self.il_fraction is not None else ""
        return f"{self.task} {self.encoder}{' (frozen)' if self.freeze else ''}{frac} seed {self.seed}"

    def as_dict(self) -> dict[str, Any]:
        return asdict(self)


def expand_cells(task: str, encoders: Iterable[str], fractions: Iterable[float] | None, seeds: Iterable[int],
                 profile: str, freeze: bool = False, scenario: str | None = None) -> list[Cell]:
    """The cross product, in order encoder → fraction → seed; validates names and ranges."""
    if task not in TASKS:
        raise ConfigError(f"unknown --task {task!r}; available: {', '.join(TASKS)}")
    encoders, seeds = list(encoders), [int(s) for s in seeds]
    if not encoders:
        raise ConfigError("--encoders must name at least one encoder")
    if not seeds:
        raise ConfigError("--seeds must name at least one seed")
    from aco_bench.encoders.registry import parse_encoder_name

    for e in encoders:
        parse_encoder_name(e)  # unknown names fail here, listing the known ones
    if task == "rl":
        if fractions:
            raise ConfigError("--il-fractions is an option of --task il (RL cells are encoder × seed)")
        fracs: list[float | None] = [None]
    else:
        fracs = [float(f) for f in (fractions or [])]
        if not fracs:
            raise ConfigError("--il-fractions must name at least one fraction")
        for f in fracs:
            if not 0.0 < f <= 1.0:
                raise ConfigError(f"--il-fractions: {f} is not in (0, 1]")
    out, seen = [], set()
    for e in encoders:
        for f in fracs:
            for s in seeds:
                cell = Cell(task, e, f, s, profile, freeze, scenario if task == "il" else None)
                if cell not in seen:
                    seen.add(cell)
                    out.append(cell)
    return out


def _recipe(task: str) -> int:
    if task == "il":
        from aco_bench.il.run import RECIPE
    else:
        from aco_bench.rl.run import RECIPE  # type: ignore[no-redef]
    return RECIPE


def finished_run(store: ResultsStore, cell: Cell) -> dict[str, Any] | None:
    """A finished run of ``cell`` with the current recipe in ``store``, or None (then the cell runs;
    the job itself still reuses an identical finished run by its content hash)."""
    for r in store.runs(task=cell.task, encoder=cell.encoder, seed=cell.seed, profile=cell.profile,
                        freeze=int(cell.freeze), status="finished"):
        if cell.task == "il":
            if r["il_fraction"] is None or abs(float(r["il_fraction"]) - float(cell.il_fraction or 0)) > 1e-9:
                continue
            if cell.scenario is not None and r["scenario"] != cell.scenario:
                continue
        config = json.loads(r["config"] or "{}")
        if config.get("recipe") != _recipe(cell.task):
            continue
        if cell.task == "rl":
            from aco_bench.rl.profiles import get_rl_profile

            if config.get("steps") != get_rl_profile(cell.profile).total_steps:
                continue  # trained with another --steps than the sweep's (the profile's)
        if cell.task == "il" and cell.scenario is None and r["scenario"] != config.get("profile", {}).get(
                "demo_scenario", r["scenario"]):
            continue
        return r
    return None
