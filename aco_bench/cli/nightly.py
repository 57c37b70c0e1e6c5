"""``aco-bench nightly``: run the versioned nightly suite and compare it with the committed baseline."""

from __future__ import annotations

import datetime as dt
from pathlib import Path
from typing import Optional

import typer


def register(app: typer.Typer) -> None:
    @app.command("nightly")
    def nightly(
        suite: str = typer.Option("nightly", help="Suite name in scenarios/nightly/ or a YAML path."),
        baseline: Path = typer.Option(Path("reports/nightly-baseline.json"), help="Baseline JSON to compare with."),
        update_baseline: bool = typer.Option(False, "--update-baseline", help="Rewrite the baseline from this "
                                             "night's results (atomically) instead of comparing."),
        summary: Optional[Path] = typer.Option(None, help="Markdown summary (default "
                                               "reports/nightly/SUITE-YYYYmmdd-HHMM.md)."),
        workers: int = typer.Option(1, help="Parallel cell processes (local backend)."),
        skip_benchmarks: bool = typer.Option(False, "--skip-benchmarks", help="Do not run the suite's benchmark "
                                             "commands (their figures are then reported missing)."),
        device: str = typer.Option("auto", help="auto | cpu | cuda."),
        run_dir: Optional[Path] = typer.Option(None, help="Run directory (default ./runs); cached artefacts "
                                               "and finished cells are reused."),
        store: Optional[Path] = typer.Option(None, help="Results database (default RUN_DIR/nightly/SUITE-vN-code-FP"
                                             ".sqlite: one per code fingerprint, so code changes are re-measured; "
                                             "cells finished in a given store are reused as they are)."),
    ) -> None:
        """Exit 1 on a regression (or a missing figure), 0 otherwise; 2 on bad input."""
        from aco_bench.paths import code_fingerprint, run_root
        from aco_bench.report import nightly as nt
        from aco_bench.results.store import ResultsStore
        from aco_bench.sweep import SweepRequest, run_sweep

        s, suite_path = nt.load_suite(suite)
        base = None if update_baseline else nt.load_baseline(baseline, s)  # refuse a wrong baseline first
        root = run_root(run_dir)
        code = code_fingerprint()  # once: the store, the summary and the baseline name the same code
        store_path = store or nt.default_store(s, root, code)
        result = run_sweep(SweepRequest(tuple(nt.suite_cells(s)), workers=workers, device=device, run_dir=root,
                                        store=store_path), echo=typer.echo)
        current = {"cells": nt.collect_results(s, ResultsStore(store_path)),
                   "benchmarks": {} if skip_benchmarks else nt.run_benchmarks(s)}
        done = sum(o.status == "done" for o in result.outcomes)
        note = (f"Cells: {done} run tonight, {sum(o.status == 'skipped' for o in result.outcomes)} reused from the "
                f"store, {len(result.failed)} failed. Store `{store_path.name}`, code fingerprint "
                f"{code}.")
        if update_baseline:
            if result.failed:
                typer.secho("refusing to write a baseline: some cells failed", err=True)
                raise typer.Exit(1)
            nt.write_baseline(baseline, nt.baseline_payload(s, current, code))
            typer.echo(f"baseline written: {baseline} (suite {s.name} v{s.version})")
            return
        assert base is not None
        verdicts = nt.compare(s, base, current)
        failed = bool(result.failed) or any(v.status in ("regression", "missing") for v in verdicts)
        typer.echo(nt.verdict_table(verdicts))
        stamp = dt.datetime.now(dt.timezone.utc).strftime("%Y%m%d-%H%M")
        out = summary or Path("reports") / "nightly" / f"{s.name}-{stamp}.md"
        nt.write_summary(out, nt.summary_markdown(s, suite_path, baseline, verdicts, failed, note))
        typer.echo(f"{'REGRESSION' if failed else 'pass'}: summary in {out}")
        if failed:
            raise typer.Exit(1)
