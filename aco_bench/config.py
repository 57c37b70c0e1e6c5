"""Validated settings loaded from YAML.

Every settings file (scenario, town, suite, weather, expert, profile) is a pydantic model that
forbids unknown keys; :func:`load_yaml_model` reads it with ``yaml.safe_load`` and turns any
validation problem into a :class:`~aco_bench.errors.ConfigError` naming the file and the field.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any, TypeVar

import pydantic
import yaml

from aco_bench.errors import ConfigError


class StrictModel(pydantic.BaseModel):
    """Base for settings: unknown keys are errors, instances are immutable."""

    model_config = pydantic.ConfigDict(extra="forbid", frozen=True)


M = TypeVar("M", bound=pydantic.BaseModel)


def read_yaml(path: str | os.PathLike[str]) -> Any:
    """``yaml.safe_load`` a file; a missing or unparsable file is a ConfigError naming it."""
    p = Path(path)
    if not p.is_file():
        raise ConfigError(f"{p}: file not found")
    try:
        with open(p, encoding="utf-8") as fh:
            return yaml.safe_load(fh)
    except yaml.YAMLError as exc:
        raise ConfigError(f"{p}: not valid YAML: {exc}") from exc


def format_validation_error(exc: pydantic.ValidationError, source: str) -> str:
    """One line per problem: ``source: field.path: message``."""
    lines = []
    for err in exc.errors():
        loc = ".".join(str(x) for x in err["loc"]) or "(top level)"
        msg = err["msg"]
        if err["type"] == "extra_forbidden":
            msg = "unknown field"
        elif err["type"] == "missing":
            msg = "missing field"
        lines.append(f"{source}: {loc}: {msg}")
    return "\n".join(lines)


def validate_model(model: type[M], data: Any, source: str) -> M:
    """Validate ``data`` against ``model``; errors name ``source`` and each bad field."""
    if data is None:
        data = {}
    if not isinstance(data, dict):
        raise ConfigError(f"{source}: expected a mapping at the top level, got {type(data).__name__}")
    try:
        return model.model_validate(data)
    except pydantic.ValidationError as exc:
        raise ConfigError(format_validation_error(exc, source)) from None


def load_yaml_model(path: str | os.PathLike[str], model: type[M]) -> M:
    """Read ``path`` with ``yaml.safe_load`` and validate it as ``model``."""
    return validate_model(model, read_yaml(path), str(path))
