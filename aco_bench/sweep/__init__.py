"""Sweeps over encoders × IL fractions × seeds: one job per cell, on a local process pool or as Ray
tasks, resumable through the results store (:mod:`aco_bench.sweep.run`)."""

from aco_bench.sweep.cells import Cell, expand_cells, finished_run
from aco_bench.sweep.run import CellOutcome, SweepRequest, SweepResult, run_sweep

__all__ = ["Cell", "CellOutcome", "SweepRequest", "SweepResult", "expand_cells", "finished_run", "run_sweep"]
