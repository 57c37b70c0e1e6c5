"""Runs of the results store as per-run summaries (what every report section is computed from)."""

from __future__ import annotations

import json
from collections import Counter
from dataclasses import dataclass, field
from typing import Any, Iterable

from aco_bench.errors import ConfigError
from aco_bench.results.store import RUN_COLUMNS, ResultsStore

_TYPES: dict[str, type] = {"seed": int, "il_fraction": float, "freeze": int}


@dataclass(frozen=True)
class RunSummary:
    """One stored run and its evaluation episodes, reduced to what reports need."""

    run: dict[str, Any]  # the runs-table row
    episodes: tuple[dict[str, Any], ...]
    curve: tuple[dict[str, Any], ...] = ()
    causes: Counter = field(default_factory=Counter)  # termination cause → episodes
    infractions: Counter = field(default_factory=Counter)  # infraction → total count

    @property
    def key(self) -> str:
        return self.run["run_key"]

    @property
    def encoder(self) -> str:
        return self.run["encoder"]

    @property
    def freeze(self) -> bool:
        return bool(self.run["freeze"])

    @property
    def n(self) -> int:
        return len(self.episodes)

    @property
    def success_rate(self) -> float:
        """Share of successful episodes [0, 1]."""
        return sum(bool(e["success"]) for e in self.episodes) / max(self.n, 1)

    @property
    def route_completion(self) -> float:
        """Mean route completion over the episodes [0, 1]."""
        return sum(float(e["route_completion"] or 0.0) for e in self.episodes) / max(self.n, 1)

    def metric(self, name: str) -> float:
        return {"success_rate": self.success_rate, "route_completion": self.route_completion}[name]


def parse_filters(items: Iterable[str]) -> dict[str, Any]:
    """``["encoder=aco", "profile=smoke", "freeze=true"]`` → typed ``runs(**where)`` arguments."""
    out: dict[str, Any] = {}
    for item in items:
        if "=" not in item:
            raise ConfigError(f"--filter {item!r}: expected COLUMN=VALUE (columns: {', '.join(RUN_COLUMNS)})")
        k, v = (s.strip() for s in item.split("=", 1))
        if k not in RUN_COLUMNS:
            raise ConfigError(f"--filter {item!r}: unknown column {k!r}; columns: {', '.join(RUN_COLUMNS)}")
        kind = _TYPES.get(k, str)
        try:
            if k == "freeze":
                out[k] = int(v.lower() in ("1", "true", "yes")) if v.lower() in ("0", "1", "true", "false", "yes",
                                                                                   "no") else int(v)
            else:
                out[k] = kind(v)
        except ValueError:
            raise ConfigError(f"--filter {item!r}: {k} must be {kind.__name__}") from None
    return out


def load_runs(store: ResultsStore, where: dict[str, Any] | None = None) -> list[RunSummary]:
    """Finished runs (unless ``where`` names a status) matching ``where``. When a cell (task, encoder,
    fraction, seed, profile, freeze, scenario) was run more than once, the latest run is kept."""
    where = dict(where or {})
    where.setdefault("status", "finished")
    latest: dict[tuple, dict[str, Any]] = {}
    for r in store.runs(**where):  # ordered by started_at: later runs replace earlier ones
        cell = (r["task"], r["encoder"], r["il_fraction"], r["seed"], r["profile"], r["freeze"], r["scenario"])
        latest[cell] = r
    out = []
    for r in sorted(latest.values(), key=lambda r: r["started_at"] or 0):
        eps = store.episodes(r["run_key"])
        causes = Counter(e["cause"] for e in eps)
        infr: Counter = Counter()
        for e in eps:
            infr.update({k: int(v) for k, v in (e["infractions"] or {}).items()})
        out.append(RunSummary(r, tuple(eps), tuple(store.curves(r["run_key"])), causes, infr))
    return out


def timings(run: dict[str, Any]) -> dict[str, float]:
    return json.loads(run.get("timings") or "{}")
