"""Robust aggregates with rliable: IQM with 95 % stratified-bootstrap intervals per encoder, and the
probability of improvement of each encoder over a baseline encoder.

Score matrices are (runs = seeds, tasks = IL fractions) per encoder over the fractions that every
compared encoder has; a seed enters an encoder's matrix only if it has every one of those fractions.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass

import numpy as np

from aco_bench.report.data import RunSummary


@dataclass(frozen=True)
class Interval:
    point: float
    low: float
    high: float
    runs: int
    tasks: int


def score_matrices(runs: list[RunSummary], metric: str, freeze: bool = False) -> dict[str, np.ndarray]:
    """``{encoder: (seeds, fractions) array}`` over the fractions common to all encoders."""
    by: dict[str, dict[int, dict[float, float]]] = {}
    for r in runs:
        if r.run["task"] != "il" or r.freeze != freeze or r.run["il_fraction"] is None:
            continue
        by.setdefault(r.encoder, {}).setdefault(int(r.run["seed"]), {})[float(r.run["il_fraction"])] = r.metric(metric)
    if not by:
        return {}
    fracs = sorted(set.intersection(*({f for s in seeds.values() for f in s} for seeds in by.values())))
    out = {}
    for enc, seeds in by.items():
        rows = [[s[f] for f in fracs] for _, s in sorted(seeds.items()) if all(f in s for f in fracs)]
        if rows and fracs:
            out[enc] = np.asarray(rows, dtype=np.float64)
    return out


def _rly():
    from rliable import library as rly, metrics

    return rly, metrics


def iqm_intervals(matrices: dict[str, np.ndarray], reps: int = 2000, seed: int = 0) -> dict[str, Interval]:
    """IQM over (seed, fraction) scores per encoder with a 95 % stratified-bootstrap interval."""
    if not matrices:
        return {}
    rly, metrics = _rly()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        point, ci = rly.get_interval_estimates(matrices, lambda x: np.array([metrics.aggregate_iqm(x)]), reps=reps,
                                               random_state=np.random.RandomState(seed))
    return {k: Interval(float(point[k][0]), float(ci[k][0, 0]), float(ci[k][1, 0]), *matrices[k].shape)
            for k in matrices}


def improvement_over(matrices: dict[str, np.ndarray], baseline: str, reps: int = 2000,
                     seed: int = 0) -> dict[str, Interval]:
    """P(encoder > baseline) with a 95 % stratified (independent) bootstrap interval, per encoder."""
    if baseline not in matrices:
        return {}
    rly, metrics = _rly()
    pairs = {f"{k},{baseline}": [matrices[k], matrices[baseline]] for k in matrices if k != baseline}
    if not pairs:
        return {}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        point, ci = rly.get_interval_estimates(
            pairs, lambda x, y: np.array([metrics.probability_of_improvement(x, y)]), reps=reps,
            random_state=np.random.RandomState(seed))
    return {k.split(",")[0]: Interval(float(point[k][0]), float(ci[k][0, 0]), float(ci[k][1, 0]),
                                      *matrices[k.split(",")[0]].shape) for k in pairs}
