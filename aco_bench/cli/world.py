"""World commands: ``aco-bench scenarios`` and ``aco-bench routes``."""

from __future__ import annotations

from pathlib import Path
from typing import Optional

import typer


def register(app: typer.Typer) -> None:
    @app.command("scenarios")
    def scenarios() -> None:
        """List the registered scenarios: name, town, role, density, suite, weather split."""
        from aco_bench.world.scenario import list_scenarios

        rows = [(s.name, s.town.name, s.spec.role, s.spec.density, s.spec.suite, s.spec.weathers)
                for s in list_scenarios()]
        header = ("name", "town", "role", "density", "suite", "weathers")
        widths = [max(len(r[i]) for r in [header, *rows]) for i in range(len(header))]
        typer.echo("  ".join(h.ljust(w) for h, w in zip(header, widths)).rstrip())
        for row in rows:
            typer.echo("  ".join(v.ljust(w) for v, w in zip(row, widths)).rstrip())

    @app.command("routes")
    def routes(
        town: str = typer.Option(..., help="Registered town name or path of a town YAML file."),
        seed: int = typer.Option(0, help="Seed of the deterministic route choice."),
        write: bool = typer.Option(False, "--write", help="Write the route sets into the town file."),
        run_dir: Optional[Path] = typer.Option(None, help="Run directory (network cache)."),
    ) -> None:
        """Generate the CoRL2017-like route sets (25 per set) for a town; print or --write them."""
        from aco_bench.paths import cache_root
        from aco_bench.world.network import TownNetwork, town_network_path
        from aco_bench.world.routegen import generate_route_sets, write_routes
        from aco_bench.world.scenario import load_town

        spec, path = load_town(town, relative_to=Path.cwd())
        network = TownNetwork(town_network_path(spec, path.parent, cache_root(run_dir)))
        try:
            sets = generate_route_sets(network, seed=seed)
        except ValueError as exc:
            from aco_bench.errors import ConfigError

            raise ConfigError(str(exc)) from None
        for name, rs in sets.items():
            typer.echo(f"{name}: {len(rs)} routes")
        if write:
            write_routes(path, sets)
            typer.echo(f"written to {path}")
