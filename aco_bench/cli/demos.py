"""``aco-bench demos``: record noisy-expert demonstrations."""

from __future__ import annotations

from pathlib import Path
from typing import Optional

import typer


def register(app: typer.Typer) -> None:
    @app.command("demos")
    def demos(
        scenario: str = typer.Option("town01-navigation-dynamic", help="Scenario name or YAML path."),
        episodes: int = typer.Option(50, help="Episodes to record (paper: 50 ≈ 40K transitions)."),
        seed: int = typer.Option(0, help="Base seed: episode i uses seed + i."),
        expert: str = typer.Option("default", help="Expert settings: a name in expert/ or a YAML path."),
        out: Optional[Path] = typer.Option(None, help="Folder of the set (default: content-addressed in the run dir)."),
        run_dir: Optional[Path] = typer.Option(None, help="Run directory (default ./runs)."),
    ) -> None:
        """Drive the noisy PID expert and write one HDF5 file per episode (resumable, reused by hash)."""
        from aco_bench.demos.collect import DemoRequest, collect_demos
        from aco_bench.demos.store import read_index

        folder = collect_demos(DemoRequest(scenario, episodes=episodes, seed=seed, expert=expert),
                               run_dir=run_dir, out=out)
        _, entries = read_index(folder)
        ok = sum(e.cause == "success" for e in entries)
        typer.echo(f"{folder}: {len(entries)} episodes, {sum(e.transitions for e in entries)} transitions, "
                   f"{ok} reached the goal")
