"""Report figures as PNG bytes (matplotlib, Agg; rliable's plot_utils for the robust aggregates)."""

from __future__ import annotations

import io
import warnings
from collections import Counter

import numpy as np

from aco_bench.report.robust import Interval


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _png(fig) -> bytes:
    plt = _plt()
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110, bbox_inches="tight")
    plt.close(fig)
    return buf.getvalue()


def iqm_png(intervals: dict[str, dict[str, Interval]], order: list[str]) -> bytes:
    """``intervals[metric label][encoder]`` → rliable interval plot (one panel per metric) [%]."""
    from rliable import plot_utils

    metrics = list(intervals)
    algos = [a for a in order if all(a in intervals[m] for m in metrics)]
    point = {a: np.array([100 * intervals[m][a].point for m in metrics]) for a in algos}
    ci = {a: np.array([[100 * intervals[m][a].low for m in metrics], [100 * intervals[m][a].high for m in metrics]])
          for a in algos}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        fig, _ = plot_utils.plot_interval_estimates(point, ci, metric_names=metrics, algorithms=algos,
                                                    xlabel="IQM [%] (95 % stratified bootstrap CI)",
                                                    subfigure_width=3.6, row_height=0.5)
    return _png(fig)


def poi_png(poi: dict[str, Interval], baseline: str) -> bytes:
    """P(encoder > baseline) with intervals (rliable's plot)."""
    from rliable import plot_utils

    plt = _plt()
    est = {f"{k},{baseline}": v.point for k, v in poi.items()}
    ci = {f"{k},{baseline}": np.array([v.low, v.high]) for k, v in poi.items()}
    fig, ax = plt.subplots(figsize=(4.5, 0.6 + 0.45 * len(est)))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        plot_utils.plot_probability_of_improvement(est, ci, ax=ax, xticks=[0.0, 0.25, 0.5, 0.75, 1.0])
    return _png(fig)


def stacked_png(counts: dict[str, Counter], title: str, xlabel: str, normalise: bool, order: list[str]) -> bytes:
    """Horizontal stacked bars: one bar per label (encoder), one segment per key (cause/infraction)."""
    plt = _plt()
    labels = [k for k in order if k in counts]
    keys = sorted({k for c in counts.values() for k in c if c[k]})
    fig, ax = plt.subplots(figsize=(7.0, 0.8 + 0.45 * len(labels)))
    left = np.zeros(len(labels))
    cmap = plt.get_cmap("tab10")
    for i, key in enumerate(keys):
        vals = np.array([counts[lab][key] for lab in labels], dtype=float)
        if normalise:
            tot = np.array([max(sum(counts[lab].values()), 1) for lab in labels], dtype=float)
            vals = 100 * vals / tot
        ax.barh(labels, vals, left=left, color=cmap(i % 10), label=key)
        left += vals
    ax.set_title(title)
    ax.set_xlabel(xlabel)
    ax.invert_yaxis()
    if keys:
        ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    else:
        ax.text(0.5, 0.5, "none", transform=ax.transAxes, ha="center")
    return _png(fig)


def curves_png(groups: dict[str, list[dict[int, float]]], title: str) -> bytes:
    """Route completion [%] vs env steps: mean over seeds with a ±1 std band, one line per label."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=(6.4, 4.0))
    for label, seeds in sorted(groups.items()):
        steps = sorted(set().union(*seeds))
        vals = [[s[x] for s in seeds if x in s] for x in steps]
        mean = np.array([np.mean(v) for v in vals]) * 100
        std = np.array([np.std(v, ddof=1) if len(v) > 1 else 0.0 for v in vals]) * 100
        line, = ax.plot(steps, mean, marker="o", ms=3, label=f"{label} ({len(seeds)} seed{'s' * (len(seeds) > 1)})")
        ax.fill_between(steps, mean - std, mean + std, color=line.get_color(), alpha=0.2, linewidth=0)
    ax.set_xlabel("environment steps")
    ax.set_ylabel("route completion [%]")
    ax.set_title(title)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    return _png(fig)
