"""``aco-bench run`` (the main job) and ``aco-bench results``."""

from __future__ import annotations

import csv
import io
import json
import sys
from pathlib import Path
from typing import Optional

import typer

from aco_bench.errors import ConfigError


def _seeds(text: str) -> tuple[int, ...]:
    try:
        seeds = tuple(int(s) for s in text.split(",") if s.strip() != "")
    except ValueError:
        raise ConfigError(f"--seeds must be comma-separated integers, got {text!r}") from None
    if not seeds:
        raise ConfigError("--seeds must name at least one seed")
    return seeds


def register(app: typer.Typer) -> None:
    @app.command("run")
    def run(
        encoder: str = typer.Option(..., help="random | imagenet | autoencoder | moco | aco | checkpoint:PATH (+ -bn)."),
        il_fraction: float = typer.Option(1.0, help="Share of the demonstrations to train on, in (0, 1]."),
        task: str = typer.Option("il", help="il (CILRS imitation) | rl (PPO)."),
        scenario: Optional[str] = typer.Option(None, help="Demonstration scenario (default: the profile's)."),
        seeds: str = typer.Option("0,1,2", help="Comma-separated training seeds."),
        profile: str = typer.Option("quick", help="smoke | quick | paper."),
        device: str = typer.Option("auto", help="auto | cpu | cuda."),
        freeze: bool = typer.Option(False, "--freeze", help="Keep the backbone fixed (frozen-backbone table)."),
        run_dir: Optional[Path] = typer.Option(None, help="Run directory (default ./runs)."),
        store: Optional[Path] = typer.Option(None, help="Results database (default RUN_DIR/results.sqlite)."),
        steps: Optional[int] = typer.Option(None, help="rl: env steps to train (default: the profile's)."),
        envs: Optional[int] = typer.Option(None, "--envs", help="rl: parallel environments (default: the "
                                           "profile's; capped at the CPU count)."),
        resume: Optional[Path] = typer.Option(None, help="rl: continue from this PPO checkpoint (one seed)."),
        record: str = typer.Option("failed", help="Rerun replays of evaluation episodes: failed | all | none "
                                   "(RUN_DIR/replays/RUN_KEY, see `aco-bench replay`)."),
    ) -> None:
        """IL: demonstrations → encoder → CILRS per seed → test-town evaluation → the paper's Table 1 row.
        RL: encoder → PPO per seed, evaluated on fixed routes → route-completion curves and their PNG."""
        from aco_bench.replay.record import set_record_policy

        set_record_policy(record)
        if task == "rl":
            _run_rl(encoder, seeds, profile, device, freeze, run_dir, store, steps, envs, resume)
            return
        if task != "il":
            raise ConfigError(f"unknown --task {task!r}; available: il, rl")
        for name, value in (("--steps", steps), ("--envs", envs), ("--resume", resume)):
            if value is not None:
                raise ConfigError(f"{name} is an option of --task rl")
        from aco_bench.il.run import ILRunRequest, format_row, run_il

        req = ILRunRequest(encoder=encoder, il_fraction=il_fraction, seeds=_seeds(seeds), profile=profile,
                           scenario=scenario, device=device, freeze=freeze, run_dir=run_dir, store=store)
        try:
            result = run_il(req)
        except KeyboardInterrupt:
            typer.secho("interrupted: the run is marked 'interrupted'; the same command resumes from the last "
                        "epoch checkpoint", err=True)
            raise typer.Exit(130)
        for seed, rec, reused in zip(req.seeds, result.per_seed, result.reused):
            typer.echo(f"seed {seed}: success {100 * rec['success_rate']:.1f} %, route completion "
                       f"{100 * rec['route_completion']:.1f} % over {rec['episodes']} episodes"
                       f"{' (reused from the results store)' if reused else ''}")
        typer.echo(format_row(req, result))

    def _run_rl(encoder: str, seeds: str, profile: str, device: str, freeze: bool, run_dir: Optional[Path],
                store: Optional[Path], steps: Optional[int], envs: Optional[int], resume: Optional[Path]) -> None:
        from aco_bench.rl.run import RLRunRequest, format_row, run_rl

        req = RLRunRequest(encoder=encoder, seeds=_seeds(seeds), profile=profile, steps=steps, n_envs=envs,
                           freeze=freeze, device=device, run_dir=run_dir, store=store, resume=resume)
        try:
            result = run_rl(req)
        except KeyboardInterrupt:
            typer.secho("interrupted: the run is marked 'interrupted'; the same command resumes from the last "
                        "evaluation checkpoint", err=True)
            raise typer.Exit(130)
        for seed, rec, reused in zip(req.seeds, result.per_seed, result.reused):
            curve = ", ".join(f"{c['env_steps']}: {100 * c['route_completion']:.1f}" for c in rec["curve"])
            typer.echo(f"seed {seed}: final route completion {100 * rec['route_completion']:.1f} %, success "
                       f"{100 * rec['success_rate']:.1f} % over {rec['episodes']} episodes"
                       f"{' (reused from the results store)' if reused else ''}; curve (steps: %) {curve}")
        typer.echo(format_row(req, result))
        typer.echo(f"route completion vs env steps: {result.plot}")

    @app.command("results")
    def results(
        encoder: Optional[str] = typer.Option(None, help="Only runs of this encoder."),
        task: Optional[str] = typer.Option(None, help="il | rl."),
        status: Optional[str] = typer.Option("finished", help="running | finished | interrupted | failed."),
        fmt: str = typer.Option("table", "--format", help="table | json | csv."),
        run_dir: Optional[Path] = typer.Option(None, help="Run directory (default ./runs)."),
        store: Optional[Path] = typer.Option(None, help="Results database (default RUN_DIR/results.sqlite)."),
    ) -> None:
        """List runs from the results store with their success rate and route completion."""
        from aco_bench.results.store import ResultsStore, default_store_path

        path = store or default_store_path(run_dir)
        if not Path(path).is_file():
            raise ConfigError(f"no results store at {path}; run `aco-bench run ...` first")
        db = ResultsStore(path)
        rows = []
        for r in db.runs(encoder=encoder, task=task, status=status):
            eps = db.episodes(r["run_key"])
            n = len(eps)
            rows.append({"run_key": r["run_key"], "task": r["task"], "encoder": r["encoder"],
                         "il_fraction": r["il_fraction"], "seed": r["seed"], "profile": r["profile"],
                         "freeze": bool(r["freeze"]), "status": r["status"], "episodes": n,
                         "success_rate": (sum(e["success"] for e in eps) / n) if n else None,
                         "route_completion": (sum(e["route_completion"] for e in eps) / n) if n else None,
                         "renderer": r["renderer"], "device": r["device"], "code_version": r["code_version"]})
        if fmt == "json":
            typer.echo(json.dumps(rows, indent=2))
        elif fmt == "csv":
            buf = io.StringIO()
            writer = csv.DictWriter(buf, fieldnames=list(rows[0]) if rows else ["run_key"])
            writer.writeheader()
            writer.writerows(rows)
            sys.stdout.write(buf.getvalue())
        elif fmt == "table":
            cols = ("run_key", "encoder", "il_fraction", "seed", "profile", "freeze", "status", "episodes",
                    "success_rate", "route_completion")
            fmtv = lambda v: f"{v:.3f}" if isinstance(v, float) else str(v)  # noqa: E731
            table = [[fmtv(r[c]) for c in cols] for r in rows]
            widths = [max(len(c), *(len(t[i]) for t in table)) if table else len(c) for i, c in enumerate(cols)]
            typer.echo("  ".join(c.ljust(w) for c, w in zip(cols, widths)))
            for t in table:
                typer.echo("  ".join(v.ljust(w) for v, w in zip(t, widths)))
        else:
            raise ConfigError(f"unknown --format {fmt!r}; use table, json or csv")
