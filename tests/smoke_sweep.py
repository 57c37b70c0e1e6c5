"""One real smoke sweep per test session, shared by the report / nightly / sweep tests:
``random`` × IL fractions 0.5, 1.0 × seed 0 (profile smoke), built once under pytest's base temp."""

from __future__ import annotations

from pathlib import Path

from aco_bench.sweep import SweepRequest, expand_cells, run_sweep

ENCODERS, FRACTIONS, SEEDS, PROFILE = ("random",), (0.5, 1.0), (0,), "smoke"


def smoke_cells():
    return expand_cells("il", ENCODERS, FRACTIONS, SEEDS, PROFILE)


def smoke_sweep(tmp_path_factory) -> tuple[Path, Path]:
    """(run_dir, store) of the session's smoke sweep, running it on first use (~2 min on 2 cores)."""
    base = tmp_path_factory.getbasetemp() / "smoke-sweep"
    run_dir, store = base / "runs", base / "runs" / "results.sqlite"
    marker = base / "done"
    if not marker.exists():
        result = run_sweep(SweepRequest(tuple(smoke_cells()), run_dir=run_dir, store=store), echo=lambda s: None)
        assert not result.failed, [o.error for o in result.failed]
        marker.write_text("ok")
    return run_dir, store
