"""``aco-bench drive``: drive a scenario and write an MP4 and a PNG contact sheet to look at."""

from __future__ import annotations

from pathlib import Path
from typing import Optional

import typer

from aco_bench.errors import ConfigError


def register(app: typer.Typer) -> None:
    @app.command("drive")
    def drive(
        scenario: str = typer.Option("town01-navigation-dynamic", help="Scenario name or YAML path."),
        weather: Optional[str] = typer.Option(None, help="Weather preset (default: drawn from the scenario's split)."),
        policy: str = typer.Option("expert", help="expert (the clean PID expert) | random (uniform actions)."),
        steps: int = typer.Option(300, help="Steps to drive (10 per second); episodes restart when they end."),
        route: Optional[int] = typer.Option(None, help="Route index (default: drawn from the seed)."),
        seed: int = typer.Option(0, help="Episode seed."),
        out: Path = typer.Option(Path("runs/drive"), help="Output folder for drive.mp4 and drive.png."),
        renderer: str = typer.Option("tiny", help="tiny (CPU TinyRenderer) | egl (GPU machines)."),
    ) -> None:
        """Drive with the expert or random actions; write DIR/drive.mp4 and a contact sheet DIR/drive.png."""
        import numpy as np
        from tqdm.auto import tqdm

        from aco_bench.expert import PIDExpert, load_expert_settings
        from aco_bench.world.env import TownEnv
        from aco_bench.world.viz import contact_sheet, write_mp4, write_png

        if steps <= 0:
            raise ConfigError(f"--steps must be positive, got {steps}")
        if policy not in ("expert", "random"):
            raise ConfigError(f"unknown --policy {policy!r}; use expert or random")
        env = TownEnv(scenario, weather=weather, renderer=renderer)
        frames, labels = [], []
        try:
            options = {} if route is None else {"route": route}
            obs, info = env.reset(seed=seed, options=options)
            act = PIDExpert(load_expert_settings(), env) if policy == "expert" else None
            rng = np.random.default_rng(seed)
            episode = 0
            for t in tqdm(range(steps), unit="step", desc="drive"):
                frames.append(obs["image"])
                labels.append(f"t={t / 10:.1f}s cmd={int(obs['command'])} v={float(obs['speed'][0]) * 3.6:.0f}km/h")
                action = act.predict(obs) if act is not None else rng.uniform([-1, 0, 0], [1, 1, 1]).astype(np.float32)
                obs, _, term, trunc, info = env.step(action)
                if term or trunc:
                    typer.echo(f"episode {episode} ended at t={info['time_s']:.1f}s: {info['cause']}")
                    episode += 1
                    obs, info = env.reset(seed=seed + episode)
                    if act is not None:
                        act.reset()
            weather_name = env.weather.name if env.weather else ""
            renderer_name = env.renderer_name
        finally:
            env.close()
        out.mkdir(parents=True, exist_ok=True)
        write_mp4(frames, out / "drive.mp4", fps=10.0)
        pick = np.linspace(0, len(frames) - 1, min(12, len(frames))).round().astype(int)
        sheet = contact_sheet([frames[i] for i in pick], cols=4, labels=[labels[i] for i in pick],
                              title=f"{scenario} - {weather_name} - {policy} - {renderer_name}")
        write_png(sheet, out / "drive.png")
        typer.echo(f"wrote {out / 'drive.mp4'} ({len(frames)} frames) and {out / 'drive.png'}")
