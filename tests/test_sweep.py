"""Sweeps: a killed sweep resumes without redoing finished cells; the Ray backend runs two cells on a
local Ray instance; an unreachable Ray address fails within seconds. The cells reuse the session's
smoke-sweep run directory (demonstrations, CILRS checkpoints) with fresh results stores."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from aco_bench.results.store import ResultsStore
from smoke_sweep import smoke_cells, smoke_sweep

SWEEP = ["sweep", "--encoders", "random", "--il-fractions", "0.5,1.0", "--seeds", "0", "--profile", "smoke"]


def test_unreachable_ray_address_fails_fast(tmp_path: Path) -> None:
    t0 = time.time()
    proc = subprocess.run([sys.executable, "-m", "aco_bench", *SWEEP, "--backend", "ray", "--address",
                           "127.0.0.1:1", "--run-dir", str(tmp_path)], capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2 and "no Ray cluster answers at 127.0.0.1:1" in proc.stderr, proc.stderr
    assert time.time() - t0 < 30
    assert not (tmp_path / "results.sqlite").exists()


@pytest.mark.slow
def test_killed_sweep_resumes_without_redoing_finished_cells(tmp_path_factory, tmp_path: Path) -> None:
    run_dir, _ = smoke_sweep(tmp_path_factory)
    store = tmp_path / "results.sqlite"
    cmd = [sys.executable, "-m", "aco_bench", *SWEEP, "--run-dir", str(run_dir), "--store", str(store)]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True)
    deadline = time.time() + 600
    finished: list[dict] = []
    while time.time() < deadline and proc.poll() is None:
        if store.exists():
            finished = ResultsStore(store).runs(status="finished")
            if finished:
                break
        time.sleep(0.2)
    os.killpg(proc.pid, signal.SIGKILL)  # the whole sweep, mid-way
    proc.wait(timeout=60)
    assert len(finished) == 1, "the first cell should have finished before the kill"
    first = finished[0]
    runs = ResultsStore(store).runs(status=None)
    # the second cell was in flight (``running``) or not started yet; either way it is not finished
    assert [r["status"] for r in runs if r["status"] == "finished"] == ["finished"] and len(runs) <= 2
    again = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
    assert again.returncode == 0, again.stderr[-3000:]
    assert "2 cells, 1 finished already, 1 to run" in again.stdout
    after = {r["run_key"]: r for r in ResultsStore(store).runs(status=None)}
    assert {r["status"] for r in after.values()} == {"finished"} and len(after) == 2
    assert after[first["run_key"]]["finished_at"] == first["finished_at"]  # not redone


@pytest.mark.slow
def test_ray_backend_runs_a_two_cell_sweep(tmp_path_factory, tmp_path: Path) -> None:
    ray = pytest.importorskip("ray")
    from aco_bench.sweep import SweepRequest, run_sweep

    run_dir, _ = smoke_sweep(tmp_path_factory)
    store = tmp_path / "results.sqlite"
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    try:
        lines: list[str] = []
        result = run_sweep(SweepRequest(tuple(smoke_cells()), backend="ray", run_dir=run_dir, store=store),
                           echo=lines.append)
    finally:
        ray.shutdown()
    assert [o.status for o in result.outcomes] == ["done", "done"], [o.error for o in result.outcomes]
    assert any("one Ray task" in ln for ln in lines)
    runs = ResultsStore(store).runs()
    assert len(runs) == 2 and {r["il_fraction"] for r in runs} == {0.5, 1.0}
    assert all(len(ResultsStore(store).episodes(r["run_key"])) == 2 for r in runs)
