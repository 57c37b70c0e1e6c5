"""``aco-bench sweep``: encoders × IL fractions × seeds, one job per cell, locally or on Ray."""

from __future__ import annotations

from pathlib import Path
from typing import Optional

import typer

from aco_bench.errors import ConfigError


def _list(text: str, what: str) -> list[str]:
    items = [t.strip() for t in text.split(",") if t.strip()]
    if not items:
        raise ConfigError(f"{what} must name at least one value")
    return items


def _floats(text: str, what: str) -> list[float]:
    try:
        return [float(t) for t in _list(text, what)]
    except ValueError:
        raise ConfigError(f"{what} must be comma-separated numbers, got {text!r}") from None


def _ints(text: str, what: str) -> list[int]:
    try:
        return [int(t) for t in _list(text, what)]
    except ValueError:
        raise ConfigError(f"{what} must be comma-separated integers, got {text!r}") from None


def register(app: typer.Typer) -> None:
    @app.command("sweep")
    def sweep(
        encoders: str = typer.Option(..., help="Comma-separated encoder names, e.g. random,moco,aco."),
        il_fractions: Optional[str] = typer.Option(None, help="il: comma-separated fractions, e.g. 0.1,0.2,0.4,1.0."),
        seeds: str = typer.Option("0,1,2", help="Comma-separated training seeds."),
        task: str = typer.Option("il", help="il | rl."),
        profile: str = typer.Option("quick", help="smoke | quick | paper."),
        scenario: Optional[str] = typer.Option(None, help="il: demonstration scenario (default: the profile's)."),
        freeze: bool = typer.Option(False, "--freeze", help="Frozen backbone."),
        backend: str = typer.Option("local", help="local (process pool) | ray (Ray tasks)."),
        address: Optional[str] = typer.Option(None, help="ray: cluster address (host:port, ray://host:port, auto); "
                                              "default: a local Ray instance."),
        workers: int = typer.Option(1, help="local: parallel cell processes; ray without --address: CPUs of the "
                                    "local instance."),
        cpus_per_task: float = typer.Option(1.0, help="ray: CPUs reserved per cell."),
        gpus_per_task: Optional[float] = typer.Option(None, help="ray: GPUs per cell (default 1 with --device cuda, "
                                                      "else 0)."),
        threads: int = typer.Option(1, help="torch / OpenMP threads per cell."),
        device: str = typer.Option("auto", help="auto | cpu | cuda."),
        record: str = typer.Option("failed", help="Replays of evaluation episodes: failed | all | none."),
        run_dir: Optional[Path] = typer.Option(None, help="Run directory (default ./runs); shared by all cells."),
        store: Optional[Path] = typer.Option(None, help="Results database (default RUN_DIR/results.sqlite)."),
    ) -> None:
        """Run every (encoder, fraction, seed) cell not yet finished in the results store."""
        from aco_bench.sweep import SweepRequest, expand_cells, run_sweep

        if task == "il" and il_fractions is None:
            raise ConfigError("--il-fractions is required with --task il")
        cells = expand_cells(task, _list(encoders, "--encoders"),
                             _floats(il_fractions, "--il-fractions") if il_fractions else None,
                             _ints(seeds, "--seeds"), profile, freeze, scenario)
        from aco_bench.il.profiles import get_il_profile

        if task == "il":
            get_il_profile(profile)  # unknown profiles fail before anything runs
        gpus = gpus_per_task if gpus_per_task is not None else (1.0 if device == "cuda" else 0.0)
        req = SweepRequest(tuple(cells), backend=backend, workers=workers, address=address,
                           cpus_per_task=cpus_per_task, gpus_per_task=gpus, device=device, threads_per_cell=threads,
                           record=record, run_dir=run_dir, store=store)
        result = run_sweep(req, echo=typer.echo)
        counts = {s: sum(o.status == s for o in result.outcomes) for s in ("done", "skipped", "failed")}
        typer.echo(f"sweep finished: {counts['done']} run, {counts['skipped']} skipped (finished before), "
                   f"{counts['failed']} failed")
        if result.failed:
            raise typer.Exit(1)
