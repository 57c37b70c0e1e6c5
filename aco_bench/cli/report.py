"""``aco-bench report``: tables, robust statistics, curves and provenance from the results store."""

from __future__ import annotations

from pathlib import Path
from typing import List, Optional

import typer


def register(app: typer.Typer) -> None:
    @app.command("report")
    def report(
        out: Path = typer.Option(Path("reports/latest"), help="Output folder (index.md, index.html, PNGs)."),
        filter: Optional[List[str]] = typer.Option(None, "--filter", help="COLUMN=VALUE on the runs table, "
                                                   "repeatable (e.g. profile=quick, encoder=aco, freeze=1, "
                                                   "status=finished is the default)."),
        baseline: Optional[List[str]] = typer.Option(None, "--baseline", help="Also give the probability of "
                                                     "improvement over this encoder (repeatable; random always)."),
        title: str = typer.Option("aco-bench report", help="Title of the report."),
        note: Optional[str] = typer.Option(None, help="A paragraph under the title (where the numbers come from)."),
        reps: int = typer.Option(2000, help="Bootstrap replications."),
        run_dir: Optional[Path] = typer.Option(None, help="Run directory (default ./runs)."),
        store: Optional[Path] = typer.Option(None, help="Results database (default RUN_DIR/results.sqlite)."),
    ) -> None:
        """Write the report; exits 2 when no run matches."""
        from aco_bench.report import ReportRequest, build_report, parse_filters
        from aco_bench.results.store import default_store_path

        bases = ("random",) + tuple(b for b in (baseline or []) if b != "random")
        res = build_report(ReportRequest(store or default_store_path(run_dir), out, parse_filters(filter or []),
                                         bases, title, note, reps))
        typer.echo(f"report of {res.runs} runs: {res.out / 'index.md'}, {res.out / 'index.html'}")
