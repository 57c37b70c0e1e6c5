"""``aco-bench replay RUN [--episode N] [--save PATH]``: list a run's failed episodes or open one."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path
from typing import Optional

import typer

from aco_bench.errors import ConfigError


def _has_display() -> bool:
    return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")) or sys.platform == "darwin"


def register(app: typer.Typer) -> None:
    @app.command("replay")
    def replay(
        run: str = typer.Argument(..., help="Run key (or a unique prefix of it), see `aco-bench results`."),
        episode: Optional[int] = typer.Option(None, help="Episode index to open; without it the failed "
                                              "episodes of the run are listed."),
        save: Optional[Path] = typer.Option(None, help="Copy the recording here instead of opening the viewer."),
        run_dir: Optional[Path] = typer.Option(None, help="Run directory (default ./runs)."),
        store: Optional[Path] = typer.Option(None, help="Results database (default RUN_DIR/results.sqlite)."),
    ) -> None:
        """Rerun replays of evaluation episodes (failed ones are recorded by default)."""
        from aco_bench.paths import run_root
        from aco_bench.replay.lookup import episode_replay, resolve_run, run_replays
        from aco_bench.results.store import ResultsStore, default_store_path
        from aco_bench.utils.io import atomic_path

        root = run_root(run_dir)
        path = Path(store or default_store_path(root))
        if not path.is_file():
            raise ConfigError(f"no results store at {path}; run `aco-bench run ...` first")
        db = ResultsStore(path)
        key = resolve_run(db, run)["run_key"]
        if episode is None:
            eps = run_replays(db, root, key)
            failed = [e for e in eps if not e.episode["success"]]
            typer.echo(f"run {key}: {len(eps)} episodes, {len(failed)} failed")
            for e in failed:
                d = e.episode
                typer.echo(f"  episode {e.index}: {d['scenario']} route {d['route_index']} seed {d['seed']} "
                           f"weather {d['weather']}: {d['cause']}, route completion "
                           f"{100 * (d['route_completion'] or 0):.1f} % — "
                           f"{e.path if e.exists else 'not recorded'}")
            recorded_ok = [e.index for e in eps if e.episode["success"] and e.exists]
            if recorded_ok:
                typer.echo(f"  also recorded (succeeded): episodes {', '.join(map(str, recorded_ok))}")
            return
        ep = episode_replay(db, root, key, episode)
        if save is not None:
            with atomic_path(save) as tmp:
                shutil.copyfile(ep.path, tmp)
            typer.echo(f"saved {save}")
            return
        viewer = shutil.which("rerun") or str(Path(sys.executable).with_name("rerun"))
        if not _has_display():
            typer.echo(f"no display: the recording is {ep.path}; open it where there is one with `rerun {ep.path}` "
                       "(or copy it with --save PATH)")
            return
        subprocess.run([viewer, str(ep.path)], check=False)
