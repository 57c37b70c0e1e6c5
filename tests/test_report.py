"""``aco-bench report`` on a store filled by a real smoke sweep (plus stored runs of a second encoder
with known outcomes): Table 1 numbers checked against an independent SQL + statistics computation."""

from __future__ import annotations

import re
import shutil
import sqlite3
import statistics
import subprocess
import sys
from pathlib import Path

import pytest

from aco_bench.evaluate.runner import EpisodeRecord
from aco_bench.results.store import ResultsStore
from smoke_sweep import smoke_sweep

# encoder "aco": per (fraction, seed) the successes and route completions of its 2 episodes
PLANTED = {(0.5, 0): ([1, 0], [1.0, 0.4]), (0.5, 1): ([1, 1], [1.0, 1.0]),
           (1.0, 0): ([0, 0], [0.2, 0.3]), (1.0, 1): ([1, 0], [1.0, 0.5])}


def _episode(success: int, rc: float, k: int) -> EpisodeRecord:
    cause = "success" if success else "off_road"
    infr = {"off_road": 0 if success else 1}
    return EpisodeRecord("town02-straight", k, "WetSunset", k, bool(success), rc, cause, infr, 0, 10.0, 5.0, 50, 1.0)


@pytest.fixture(scope="module")
def store(tmp_path_factory) -> Path:
    _, shared = smoke_sweep(tmp_path_factory)
    path = tmp_path_factory.mktemp("report") / "results.sqlite"
    shutil.copyfile(shared, path)
    db = ResultsStore(path)
    for (frac, seed), (succ, rc) in PLANTED.items():
        key = f"planted-aco-{frac}-{seed}"
        db.start_run(key, task="il", encoder="aco", seed=seed, profile="smoke", freeze=False, config={"recipe": 1},
                     il_fraction=frac, encoder_hash="h", code_version="test", device="cpu")
        db.finish_run(key, [_episode(s, r, k) for k, (s, r) in enumerate(zip(succ, rc))], renderer="planted",
                      timings={})
    return path


def _independent(path: Path) -> dict[tuple[str, str, float], tuple[float, float]]:
    """(encoder, metric, fraction) → (mean, std) in %, straight from SQL and the statistics module."""
    con = sqlite3.connect(path)
    rows = con.execute("SELECT r.encoder, r.il_fraction, r.seed, AVG(e.success), AVG(e.route_completion) "
                       "FROM runs r JOIN episodes e ON e.run_key = r.run_key WHERE r.status = 'finished' "
                       "GROUP BY r.run_key").fetchall()
    con.close()
    groups: dict[tuple[str, str, float], list[float]] = {}
    for enc, frac, _, sr, rc in rows:
        groups.setdefault((enc, "success", frac), []).append(100 * sr)
        groups.setdefault((enc, "route", frac), []).append(100 * rc)
    return {k: (statistics.mean(v), statistics.stdev(v) if len(v) > 1 else 0.0) for k, v in groups.items()}


def _table(md: str, heading: str) -> dict[str, list[str]]:
    block = md.split(heading, 1)[1].split("\n\n", 2)[1]
    lines = [ln for ln in block.splitlines() if ln.startswith("|")]
    header = [c.strip() for c in lines[0].strip("|").split("|")]
    return {"header": header[1:], **{c[0]: c[1:] for c in ([x.strip() for x in ln.strip("|").split("|")]
                                                           for ln in lines[2:])}}


def _cli(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "aco_bench", *args], capture_output=True, text=True, timeout=300)


@pytest.fixture(scope="module")
def report(store: Path, tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("out") / "rep"
    proc = _cli("report", "--store", str(store), "--out", str(out), "--baseline", "aco", "--reps", "500",
                "--note", "From a smoke sweep (test).")
    assert proc.returncode == 0, proc.stderr[-3000:]
    return out


def test_table1_numbers_match_an_independent_computation(store: Path, report: Path) -> None:
    md = (report / "index.md").read_text()
    expected = _independent(store)
    for metric, heading in (("success", "### IL success rate [%] (Table 1 layout)"),
                            ("route", "### IL route completion [%] (Table 1 layout)")):
        table = _table(md, heading)
        fracs = [float(h.rstrip(" %")) / 100 for h in table["header"]]
        assert fracs == [0.5, 1.0] and set(table) == {"header", "random", "aco"}
        for col, frac in enumerate(fracs):
            means = {enc: expected[(enc, metric, frac)][0] for enc in ("random", "aco")}
            for enc in ("random", "aco"):
                mean, std = expected[(enc, metric, frac)]
                text = f"{mean:.1f} ± {std:.1f}"
                bold = mean == max(means.values())
                assert table[enc][col] == (f"**{text}**" if bold else text), (metric, enc, frac)
    # spot-check one cell by hand: aco at 50 %: seeds 50 % and 100 % success → 75.0 ± 35.4
    assert "**75.0 ± 35.4**" in md


def test_report_sections_and_self_contained_html(report: Path, store: Path) -> None:
    md = (report / "index.md").read_text()
    html = (report / "index.html").read_text()
    for section in ("Robust aggregates (rliable)", "Probability of improvement over `random`",
                    "Probability of improvement over `aco`", "Termination causes and infractions", "Provenance",
                    "From a smoke sweep (test)."):
        assert section in md, section
    pngs = sorted(p.name for p in report.glob("*.png"))
    assert {"iqm_smoke.png", "causes_smoke_il.png", "infractions_smoke_il.png",
            "poi_smoke_over_random.png"} <= set(pngs)
    assert html.count("data:image/png;base64,") == len(pngs) and not re.search(r'src="(?!data:)', html)
    assert "<b>75.0 ± 35.4</b>" in html
    keys = [r["run_key"] for r in ResultsStore(store).runs()]
    assert all(k in md for k in keys)  # provenance: one row per run
    assert "pybullet-tiny" in md and "0.1.0" in md


def test_no_matching_runs_says_so(store: Path, tmp_path: Path) -> None:
    proc = _cli("report", "--store", str(store), "--out", str(tmp_path / "r"), "--filter", "encoder=nope")
    assert proc.returncode == 2 and "no runs" in proc.stderr and "encoder=nope" in proc.stderr
    bad = _cli("report", "--store", str(store), "--out", str(tmp_path / "r"), "--filter", "colour=red")
    assert bad.returncode == 2 and "unknown column 'colour'" in bad.stderr
    assert not (tmp_path / "r").exists()
