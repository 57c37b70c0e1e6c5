"""``aco-bench nightly`` on the smoke suite (its cells are the session's smoke sweep, reused from that
sweep's store via ``--store``): an unchanged rerun passes, a planted regression fails, a baseline of
another version is refused; the default store is one per code fingerprint."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from aco_bench.paths import FINGERPRINTED, code_fingerprint, scenarios_dir
from aco_bench.report.nightly import default_store, load_suite
from smoke_sweep import smoke_sweep

SUITE = scenarios_dir() / "nightly" / "smoke.yaml"


def _nightly(run_dir: Path, baseline: Path, summary: Path, *extra: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "aco_bench", "nightly", "--suite", str(SUITE), "--baseline",
                           str(baseline), "--summary", str(summary), "--run-dir", str(run_dir),
                           "--store", str(run_dir / "results.sqlite"), *extra],
                          capture_output=True, text=True, timeout=600)


@pytest.fixture(scope="module")
def setup(tmp_path_factory):
    run_dir, _ = smoke_sweep(tmp_path_factory)
    tmp = tmp_path_factory.mktemp("nightly")
    baseline = tmp / "baseline.json"
    proc = _nightly(run_dir, baseline, tmp / "s0.md", "--update-baseline")
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert "2 finished already, 0 to run" in proc.stdout  # the sweep machinery reused the smoke sweep
    return run_dir, baseline, tmp


def test_unchanged_rerun_passes(setup) -> None:
    run_dir, baseline, tmp = setup
    data = json.loads(baseline.read_text())
    assert data["suite"] == "smoke" and data["version"] == 1 and set(data["cells"]) == {"random@0.5", "random@1"}
    proc = _nightly(run_dir, baseline, tmp / "s1.md")
    assert proc.returncode == 0, proc.stdout + proc.stderr[-2000:]
    text = (tmp / "s1.md").read_text()
    assert "pass" in text.splitlines()[0] and "REGRESSION" not in text and "| random@0.5 | success_rate |" in text


def test_planted_regression_is_flagged(setup) -> None:
    run_dir, baseline, tmp = setup
    data = json.loads(baseline.read_text())
    cell = data["cells"]["random@0.5"]
    n = len(cell["route_completion"])
    cell["route_completion"] = [min(v + 0.6, 1.0) for v in cell["route_completion"]]  # the baseline was better
    cell["train_samples_per_s"] = [10 * v for v in cell["train_samples_per_s"]]  # and 10× faster
    data["cells"]["random@1"]["success_rate"] = [0.02] * n  # a drop within the tolerance: not a regression
    planted = tmp / "planted.json"
    planted.write_text(json.dumps(data))
    proc = _nightly(run_dir, planted, tmp / "s2.md")
    assert proc.returncode == 1, proc.stdout + proc.stderr[-2000:]
    text = (tmp / "s2.md").read_text()
    assert text.splitlines()[0].endswith("REGRESSION")
    rows = {tuple(c.strip() for c in ln.strip("|").split("|")[:2]): ln for ln in text.splitlines()
            if ln.startswith("| random@")}
    assert "**REGRESSION**" in rows[("random@0.5", "route_completion")]
    assert "**REGRESSION**" in rows[("random@0.5", "train_samples_per_s")]
    assert "| ok |" in rows[("random@1", "success_rate")]
    assert "**REGRESSION**" not in rows[("random@0.5", "success_rate")]


def test_baseline_of_another_version_is_refused(setup) -> None:
    run_dir, baseline, tmp = setup
    data = json.loads(baseline.read_text())
    data["version"] = 99
    other = tmp / "other.json"
    other.write_text(json.dumps(data))
    proc = _nightly(run_dir, other, tmp / "s3.md")
    assert proc.returncode == 2 and "version 99" in proc.stderr and "version 1" in proc.stderr, proc.stderr
    data["version"], data["fingerprint"] = 1, "edited"
    other.write_text(json.dumps(data))
    proc = _nightly(run_dir, other, tmp / "s4.md")
    assert proc.returncode == 2 and "edited since the baseline" in proc.stderr
    assert not (tmp / "s3.md").exists()


def test_default_store_is_one_per_code_fingerprint(tmp_path: Path) -> None:
    # a code edit gives another fingerprint, hence another default store: the cells are re-measured
    for folder, _ in FINGERPRINTED:
        (tmp_path / folder).mkdir()
    (tmp_path / "aco_bench" / "train.py").write_text("lr = 1e-4\n")
    (tmp_path / "expert" / "default.yaml").write_text("noise: 0.1\n")
    (tmp_path / "README.md").write_text("not code\n")
    first = code_fingerprint(tmp_path)
    (tmp_path / "README.md").write_text("docs change\n")
    assert code_fingerprint(tmp_path) == first
    (tmp_path / "aco_bench" / "train.py").write_text("lr = 1e-3\n")
    second = code_fingerprint(tmp_path)
    (tmp_path / "expert" / "default.yaml").write_text("noise: 0.2\n")
    assert len({first, second, code_fingerprint(tmp_path)}) == 3
    suite, _ = load_suite(SUITE)
    assert default_store(suite, tmp_path, second) == tmp_path / "nightly" / f"smoke-v1-code-{second}.sqlite"
