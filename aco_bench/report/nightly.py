"""The nightly regression: a fixed, versioned suite (``scenarios/nightly/NAME.yaml``) run through the
sweep machinery, compared with a committed baseline (``reports/nightly-baseline.json``).

- Quality: per (encoder, IL fraction) cell, the episode-level success (0/1) and route completion
  pooled over the suite's seeds. A **regression** is a drop of the mean beyond the metric's tolerance
  whose 95 % bootstrap interval of the difference (current − baseline; scipy's percentile bootstrap,
  two independent samples) lies entirely below zero.
- Speed: per cell the training speed (images/s) and the evaluation speed (env steps/s) from each
  run's timings, and the JSON figures of the suite's benchmark commands; a regression is a drop
  beyond ``speed_tolerance`` (relative).
- A baseline of another suite (name, version, or an edited definition with the same version) is
  refused, naming the difference; ``--update-baseline`` rewrites it atomically.
- Cells are measured afresh whenever the code changes: the default results store is one per suite
  version and :func:`aco_bench.paths.code_fingerprint` (``RUN_DIR/nightly/SUITE-vN-code-FP.sqlite``),
  so an unchanged rerun reuses tonight's cells and any edit to the code re-runs them. Cached
  artefacts (demonstrations, pretrained encoders) are reused by content hash as everywhere.
"""

from __future__ import annotations

import datetime as dt
import json
import os
import subprocess
import sys
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pydantic

from aco_bench.config import StrictModel, load_yaml_model
from aco_bench.errors import ConfigError
from aco_bench.paths import data_root, run_root, scenarios_dir
from aco_bench.results.store import ResultsStore
from aco_bench.utils.io import atomic_write_json, atomic_write_text, content_hash

BASELINE_FORMAT = 1
QUALITY_METRICS = ("success_rate", "route_completion")


class BenchmarkSpec(StrictModel):
    """A benchmark script whose last stdout line is one JSON object."""

    name: str
    command: list[str]  # run from the data root; "python" is replaced by this interpreter
    metrics: list[str]  # keys of the JSON object to compare (higher is better)
    timeout_s: float = 1800.0


class NightlySuite(StrictModel):
    """A nightly suite: what runs every night (``scenarios/nightly/NAME.yaml``)."""

    name: str
    version: int  # bump whenever anything below changes what the numbers mean
    description: str = ""
    task: str = "il"
    profile: str  # smoke | quick | paper; fixes the evaluation routes and weathers
    scenario: str | None = None  # demonstration scenario (None: the profile's)
    encoders: list[str] = pydantic.Field(min_length=1)
    il_fractions: list[float] = pydantic.Field(min_length=1)
    seeds: list[int] = pydantic.Field(min_length=1)
    tolerance: dict[str, float] = {"success_rate": 0.10, "route_completion": 0.05}  # absolute drops [0, 1]
    speed_tolerance: float = 0.4  # relative drop of a speed figure
    confidence: float = 0.95
    bootstrap_reps: int = 5000
    benchmarks: list[BenchmarkSpec] = []

    @pydantic.field_validator("il_fractions")
    @classmethod
    def _fractions(cls, v: list[float]) -> list[float]:
        for f in v:
            if not 0.0 < f <= 1.0:
                raise ValueError(f"IL fraction {f} is not in (0, 1]")
        return v

    @pydantic.field_validator("tolerance")
    @classmethod
    def _tolerance(cls, v: dict[str, float]) -> dict[str, float]:
        for k in v:
            if k not in QUALITY_METRICS:
                raise ValueError(f"unknown metric {k!r}; known: {', '.join(QUALITY_METRICS)}")
        return v

    def fingerprint(self) -> str:
        """Hash of the definition and of the profile's evaluation routes (what makes numbers comparable)."""
        from dataclasses import asdict

        from aco_bench.il.profiles import eval_sets_for, get_il_profile

        prof = get_il_profile(self.profile)
        routes = [asdict(es) for es in eval_sets_for(prof, self.scenario or prof.demo_scenario)]
        return content_hash({"suite": self.model_dump(exclude={"description"}), "routes": routes})


def load_suite(suite: str | os.PathLike[str]) -> tuple[NightlySuite, Path]:
    """A suite by name (``scenarios/nightly/NAME.yaml``) or by path."""
    path = Path(suite)
    if not path.suffix:
        path = scenarios_dir() / "nightly" / f"{suite}.yaml"
        if not path.is_file():
            known = sorted(p.stem for p in (scenarios_dir() / "nightly").glob("*.yaml"))
            raise ConfigError(f"unknown nightly suite {suite!r}; known: {', '.join(known) or '(none)'}")
    s = load_yaml_model(path, NightlySuite)
    if s.task != "il":
        raise ConfigError(f"{path}: task {s.task!r}: nightly suites run IL cells only")
    return s, path


# ---------------------------------------------------------------------------- measuring
def default_store(suite: NightlySuite, run_dir: str | os.PathLike[str] | None, code: str) -> Path:
    """The results store of this suite version measured with the code of fingerprint ``code``
    (:func:`aco_bench.paths.code_fingerprint`; see the module docstring)."""
    return run_root(run_dir) / "nightly" / f"{suite.name}-v{suite.version}-code-{code}.sqlite"


def suite_cells(suite: NightlySuite):
    from aco_bench.sweep.cells import expand_cells

    return expand_cells("il", suite.encoders, suite.il_fractions, suite.seeds, suite.profile, False, suite.scenario)


def collect_results(suite: NightlySuite, store: ResultsStore) -> dict[str, Any]:
    """Per cell ``encoder@fraction``: episode values per metric and speed figures, from the store."""
    from aco_bench.sweep.cells import finished_run

    cells: dict[str, Any] = {}
    for cell in suite_cells(suite):
        run = finished_run(store, cell)
        name = f"{cell.encoder}@{cell.il_fraction:g}"
        entry = cells.setdefault(name, {"runs": [], **{m: [] for m in QUALITY_METRICS},
                                        "train_samples_per_s": [], "eval_steps_per_s": []})
        if run is None:
            entry["runs"].append(None)
            continue
        eps = store.episodes(run["run_key"])
        entry["runs"].append(run["run_key"])
        entry["success_rate"] += [float(bool(e["success"])) for e in eps]
        entry["route_completion"] += [float(e["route_completion"] or 0.0) for e in eps]
        t = json.loads(run["timings"] or "{}")
        if t.get("train_samples_per_s"):
            entry["train_samples_per_s"].append(float(t["train_samples_per_s"]))
        if t.get("eval_s"):
            entry["eval_steps_per_s"].append(sum(int(e["steps"] or 0) for e in eps) / float(t["eval_s"]))
    return cells


def run_benchmarks(suite: NightlySuite) -> dict[str, float]:
    """``{benchmark.metric: value}`` from each benchmark command's last JSON line."""
    out: dict[str, float] = {}
    for b in suite.benchmarks:
        cmd = [sys.executable if c == "python" else c for c in b.command]
        proc = subprocess.run(cmd, cwd=data_root(), capture_output=True, text=True, timeout=b.timeout_s,
                              env={**os.environ, "OMP_NUM_THREADS": os.environ.get("OMP_NUM_THREADS", "1")})
        if proc.returncode != 0:
            raise ConfigError(f"benchmark {b.name} ({' '.join(b.command)}) failed with exit code {proc.returncode}:"
                              f" {proc.stderr.strip().splitlines()[-1] if proc.stderr.strip() else ''}")
        lines = [ln for ln in proc.stdout.strip().splitlines() if ln.strip().startswith("{")]
        if not lines:
            raise ConfigError(f"benchmark {b.name}: no JSON line on stdout")
        data = json.loads(lines[-1])
        for m in b.metrics:
            if m not in data:
                raise ConfigError(f"benchmark {b.name}: its JSON has no {m!r} (keys: {', '.join(data)})")
            out[f"{b.name}.{m}"] = float(data[m])
    return out


# ---------------------------------------------------------------------------- comparing
@dataclass(frozen=True)
class Verdict:
    """One compared figure: ``status`` ok | regression | improved | missing | new."""

    cell: str
    metric: str
    baseline: float | None
    current: float | None
    ci_low: float | None  # of current − baseline (quality metrics)
    ci_high: float | None
    status: str
    why: str


def diff_interval(cur: list[float], base: list[float], confidence: float, reps: int,
                  seed: int = 0) -> tuple[float, float]:
    """95 % (``confidence``) percentile-bootstrap interval of mean(cur) − mean(base), independent samples."""
    from scipy import stats

    a, b = np.asarray(cur, float), np.asarray(base, float)
    if np.ptp(a) == 0 and np.ptp(b) == 0:  # no spread: the difference is exact
        d = float(a.mean() - b.mean())
        return d, d
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        res = stats.bootstrap((a, b), lambda x, y, axis=-1: x.mean(axis=axis) - y.mean(axis=axis),
                              n_resamples=reps, confidence_level=confidence, method="percentile",
                              vectorized=True, rng=np.random.default_rng(seed))
    return float(res.confidence_interval.low), float(res.confidence_interval.high)


def compare(suite: NightlySuite, baseline: dict[str, Any], current: dict[str, Any]) -> list[Verdict]:
    out: list[Verdict] = []
    for name, base in baseline["cells"].items():
        cur = current["cells"].get(name)
        for metric in QUALITY_METRICS:
            bv = base.get(metric) or []
            cv = (cur or {}).get(metric) or []
            if not bv:
                continue
            bm = float(np.mean(bv))
            if not cv or (cur and None in cur.get("runs", [])):
                out.append(Verdict(name, metric, bm, None, None, None, "missing",
                                   "no finished run for every seed of this cell"))
                continue
            cm = float(np.mean(cv))
            lo, hi = diff_interval(cv, bv, suite.confidence, suite.bootstrap_reps)
            tol = suite.tolerance.get(metric, 0.0)
            if bm - cm > tol and hi < 0:
                st, why = "regression", f"dropped {100 * (bm - cm):.1f} points > {100 * tol:.1f}, CI excludes 0"
            elif cm - bm > tol and lo > 0:
                st, why = "improved", f"rose {100 * (cm - bm):.1f} points, CI excludes 0"
            elif bm - cm > tol:
                st, why = "ok", f"dropped {100 * (bm - cm):.1f} points but the CI includes 0"
            else:
                st, why = "ok", f"within {100 * tol:.1f} points"
            out.append(Verdict(name, metric, bm, cm, lo, hi, st, why))
        for metric in ("train_samples_per_s", "eval_steps_per_s"):
            out += _speed(suite, name, metric, base.get(metric), (cur or {}).get(metric))
    for key, bv in baseline.get("benchmarks", {}).items():
        out += _speed(suite, "benchmark", key, [bv], [current["benchmarks"][key]] if key in current.get(
            "benchmarks", {}) else [])
    for name in current["cells"]:
        if name not in baseline["cells"]:
            out.append(Verdict(name, "*", None, None, None, None, "new", "not in the baseline"))
    return out


def _speed(suite: NightlySuite, cell: str, metric: str, base: list[float] | None,
           cur: list[float] | None) -> list[Verdict]:
    if not base:
        return []
    bm = float(np.mean(base))
    if not cur:
        return [Verdict(cell, metric, bm, None, None, None, "missing", "no speed figure")]
    cm = float(np.mean(cur))
    drop = 1.0 - cm / bm if bm > 0 else 0.0
    if drop > suite.speed_tolerance:
        return [Verdict(cell, metric, bm, cm, None, None, "regression",
                        f"{100 * drop:.0f} % slower > {100 * suite.speed_tolerance:.0f} %")]
    return [Verdict(cell, metric, bm, cm, None, None, "ok", f"{100 * -drop:+.0f} %")]


# ---------------------------------------------------------------------------- baseline files
def baseline_payload(suite: NightlySuite, current: dict[str, Any], code: str) -> dict[str, Any]:
    return {"format": BASELINE_FORMAT, "suite": suite.name, "version": suite.version,
            "fingerprint": suite.fingerprint(), "code": code,
            "created": dt.datetime.now(dt.timezone.utc).isoformat(),
            **current}


def load_baseline(path: Path, suite: NightlySuite) -> dict[str, Any]:
    """The baseline at ``path``; refused (ConfigError saying why) if it belongs to another suite."""
    if not path.is_file():
        raise ConfigError(f"no nightly baseline at {path}; create it with `aco-bench nightly --suite {suite.name} "
                          "--update-baseline`")
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except json.JSONDecodeError as exc:
        raise ConfigError(f"{path}: not valid JSON: {exc}") from None
    if data.get("format") != BASELINE_FORMAT:
        raise ConfigError(f"{path}: baseline format {data.get('format')!r}, expected {BASELINE_FORMAT}")
    if data.get("suite") != suite.name:
        raise ConfigError(f"{path} is the baseline of suite {data.get('suite')!r}, not {suite.name!r}")
    if data.get("version") != suite.version:
        raise ConfigError(f"{path} is a baseline of suite {suite.name!r} version {data.get('version')}, but the "
                          f"suite is version {suite.version}: its numbers are not comparable; regenerate it with "
                          "--update-baseline")
    if data.get("fingerprint") != suite.fingerprint():
        raise ConfigError(f"{path}: suite {suite.name!r} version {suite.version} was edited since the baseline "
                          "was made (definition or evaluation routes differ): bump `version` and regenerate the "
                          "baseline with --update-baseline")
    return data


def write_baseline(path: Path, payload: dict[str, Any]) -> None:
    atomic_write_json(path, payload)


def verdict_table(verdicts: list[Verdict]) -> str:
    """Markdown table of the verdicts (quality in %, speeds as measured)."""
    def f(v: float | None, metric: str) -> str:
        if v is None:
            return "–"
        return f"{100 * v:.1f}" if metric in QUALITY_METRICS else f"{v:.1f}"

    rows = ["| cell | metric | baseline | current | 95 % CI of difference | verdict | why |",
            "| --- | --- | --- | --- | --- | --- | --- |"]
    for v in verdicts:
        ci = (f"[{100 * v.ci_low:+.1f}, {100 * v.ci_high:+.1f}]" if v.ci_low is not None else "–")
        status = f"**{v.status.upper()}**" if v.status in ("regression", "missing") else v.status
        rows.append(f"| {v.cell} | {v.metric} | {f(v.baseline, v.metric)} | {f(v.current, v.metric)} | {ci} | "
                    f"{status} | {v.why} |")
    return "\n".join(rows)


def _shown(path: Path) -> str:
    """``path`` relative to the data root when inside it (summaries are committed), else as given."""
    try:
        return Path(path).resolve().relative_to(data_root().resolve()).as_posix()
    except ValueError:
        return str(path)


def summary_markdown(suite: NightlySuite, suite_path: Path, baseline_path: Path, verdicts: list[Verdict],
                     failed: bool, sweep_note: str) -> str:
    bad = [v for v in verdicts if v.status in ("regression", "missing")]
    head = (f"# Nightly `{suite.name}` v{suite.version}: {'REGRESSION' if failed else 'pass'}\n\n"
            f"{dt.datetime.now(dt.timezone.utc).strftime('%Y-%m-%d %H:%M UTC')}; suite `{_shown(suite_path)}`, baseline "
            f"`{_shown(baseline_path)}`; profile `{suite.profile}`, encoders {', '.join(suite.encoders)}, IL fractions "
            f"{', '.join(f'{f:g}' for f in suite.il_fractions)}, seeds {', '.join(map(str, suite.seeds))}. "
            f"{sweep_note}\n\n{len(bad)} of {len(verdicts)} figures regressed or missing. Quality: success rate "
            "and route completion in %, episodes pooled over seeds; a regression is a drop beyond the tolerance "
            f"({', '.join(f'{k} {100 * v:.0f} points' for k, v in suite.tolerance.items())}) whose "
            f"{100 * suite.confidence:.0f} % bootstrap CI of the difference excludes 0. Speeds: a drop beyond "
            f"{100 * suite.speed_tolerance:.0f} %.\n\n")
    return head + verdict_table(verdicts) + "\n"


def write_summary(path: Path, text: str) -> None:
    atomic_write_text(path, text)
