"""The ``aco-bench`` command line: thin wrappers that parse, validate and call the library.

Each module in this package that defines ``register(app: typer.Typer)`` adds its commands; the
modules are found with ``pkgutil`` so that every command group lives in one file of its own.
Errors derived from :class:`aco_bench.errors.AcoBenchError` are printed as one line and exit 2.
"""

from __future__ import annotations

import importlib
import pkgutil
import sys

import typer

from aco_bench import __version__
from aco_bench.errors import AcoBenchError


def build_app() -> typer.Typer:
    """Create the Typer app with every command group registered."""
    app = typer.Typer(
        name="aco-bench",
        help="Benchmark pretrained visual encoders on downstream driving (CILRS imitation, PPO) "
        "in SUMO + pybullet towns and highway-env.",
        no_args_is_help=True,
        add_completion=False,
        pretty_exceptions_enable=False,
    )

    @app.callback(invoke_without_command=True)
    def _root(
        version: bool = typer.Option(False, "--version", help="Print the version and exit."),
    ) -> None:
        if version:
            typer.echo(f"aco-bench {__version__}")
            raise typer.Exit(0)

    for info in sorted(pkgutil.iter_modules(__path__), key=lambda m: m.name):
        module = importlib.import_module(f"{__name__}.{info.name}")
        register = getattr(module, "register", None)
        if callable(register):
            register(app)
    return app


def main(argv: list[str] | None = None) -> None:
    """Console-script entry point (click's standalone mode handles usage errors and --help)."""
    app = build_app()
    try:
        app(args=argv, prog_name="aco-bench")
    except AcoBenchError as exc:
        typer.secho(f"error: {exc}", err=True, fg=typer.colors.RED)
        sys.exit(2)
