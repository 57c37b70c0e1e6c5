"""The paper's Table 1 layout from run summaries: encoder rows × IL fraction columns, mean ± std over
seeds of each seed's metric (success rate or route completion), the best mean per column in bold."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from aco_bench.report.data import RunSummary


@dataclass(frozen=True)
class CellStat:
    """A metric over seeds: mean, sample std (ddof=1; 0 for one seed), the seeds' values."""

    mean: float
    std: float
    values: tuple[float, ...]

    @property
    def n(self) -> int:
        return len(self.values)


@dataclass(frozen=True)
class Table:
    """``cells[encoder][fraction]``; ``rows`` / ``columns`` in display order; ``best[fraction]``: the
    encoders with the highest mean in that column."""

    metric: str
    rows: tuple[str, ...]
    columns: tuple[float, ...]
    cells: dict[str, dict[float, CellStat]]
    best: dict[float, frozenset[str]]


def cell_stat(values: list[float]) -> CellStat:
    arr = np.asarray(values, dtype=np.float64)
    return CellStat(float(arr.mean()), float(arr.std(ddof=1)) if len(arr) > 1 else 0.0, tuple(values))


def encoder_order(names: set[str]) -> list[str]:
    """``random`` first, then the paper's order, then the rest alphabetically."""
    known = ["random", "imagenet", "autoencoder", "moco", "aco"]
    return sorted(names, key=lambda n: (known.index(n) if n in known else len(known), n))


def table1(runs: list[RunSummary], metric: str, freeze: bool = False) -> Table | None:
    """Table 1 for the IL runs of one freeze setting (None when there are none)."""
    groups: dict[str, dict[float, list[float]]] = {}
    for r in runs:
        if r.run["task"] != "il" or r.freeze != freeze or r.run["il_fraction"] is None:
            continue
        groups.setdefault(r.encoder, {}).setdefault(float(r.run["il_fraction"]), []).append(r.metric(metric))
    if not groups:
        return None
    cells = {e: {f: cell_stat(v) for f, v in fr.items()} for e, fr in groups.items()}
    columns = tuple(sorted({f for fr in cells.values() for f in fr}))
    best = {}
    for f in columns:
        means = {e: c[f].mean for e, c in cells.items() if f in c}
        top = max(means.values())
        best[f] = frozenset(e for e, m in means.items() if np.isclose(m, top))
    return Table(metric, tuple(encoder_order(set(cells))), columns, cells, best)


def format_cell(stat: CellStat | None, scale: float = 100.0, digits: int = 1) -> str:
    if stat is None:
        return "–"
    return f"{stat.mean * scale:.{digits}f} ± {stat.std * scale:.{digits}f}"
