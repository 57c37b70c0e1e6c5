"""Weather presets: light, sky, fog, wetness and rain of the camera world.

Presets live in ``scenarios/weathers/<name>.yaml`` (one file each, the name equal to the file
name) and are split like CARLA's benchmarks: four *training* weathers (clear noon, wet noon,
hard-rain noon, clear sunset) and two *test* weathers (wet cloudy sunset, soft-rain sunset) that
training never sees. pybullet's TinyRenderer draws the lit geometry (light direction, colour and
ambient/diffuse/specular coefficients come from here); the rest — sky gradient and clouds, fog by
depth, road wetness, rain streaks — is numpy post-processing in :mod:`aco_bench.world.scene`.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Annotated, Literal

import pydantic

from aco_bench.config import StrictModel, load_yaml_model
from aco_bench.errors import ConfigError, UnknownNameError
from aco_bench.paths import scenarios_dir

WEATHER_SPLITS = ("train", "test")

Byte = Annotated[int, pydantic.Field(ge=0, le=255)]
RGB = tuple[Byte, Byte, Byte]  # sRGB colour, 0-255 per channel
Unit = Annotated[float, pydantic.Field(ge=0.0, le=1.0)]


class WeatherSpec(StrictModel):
    """One weather preset. Angles in degrees, distances in metres, colours 0-255 RGB."""

    name: str  # must equal the file name (without .yaml)
    split: Literal["train", "test"]  # which benchmark split the weather belongs to
    description: str = ""

    # --- sun and lighting (TinyRenderer's lighting model: ambient + diffuse + specular, capped at 1)
    sun_azimuth_deg: float = pydantic.Field(default=135.0, ge=-360.0, le=360.0)  # [deg] towards the sun, 0 = east, CCW
    sun_elevation_deg: float = pydantic.Field(default=60.0, ge=0.0, le=90.0)  # [deg] above the horizon
    light_color: tuple[Unit, Unit, Unit] = (1.0, 1.0, 1.0)  # [-] multiplies the colour of lit geometry
    ambient: Unit = 0.55  # [-] ambient coefficient (faces in shadow keep this fraction)
    diffuse: Unit = 0.45  # [-] diffuse (Lambert) coefficient
    specular: Unit = 0.05  # [-] specular coefficient
    brightness: float = pydantic.Field(default=1.0, gt=0.0, le=2.0)  # [-] exposure applied to geometry colours

    # --- sky (drawn where no geometry is, and the colour that fog blends towards)
    sky_zenith: RGB = (70, 130, 215)  # colour straight up
    sky_horizon: RGB = (190, 212, 235)  # colour at (and below) the horizon
    sun_glow: Unit = 0.15  # [-] strength of the bright halo around the sun
    sun_glow_color: RGB = (255, 245, 220)
    clouds: Unit = 0.1  # [-] cloud cover of the sky (0 = none, 1 = overcast)
    cloud_color: RGB = (235, 235, 240)

    # --- fog: blend towards the sky colour by depth, f = 1 - exp(-fog_density * (d - fog_start_m))
    fog_density: float = pydantic.Field(default=0.002, ge=0.0, le=0.2)  # [1/m]
    fog_start_m: float = pydantic.Field(default=10.0, ge=0.0, le=1000.0)  # [m] no fog nearer than this

    # --- wet road and rain
    wetness: Unit = 0.0  # [-] road darkening and sky reflection on the road
    rain: Unit = 0.0  # [-] rain streak density and opacity (0 = dry)
    rain_angle_deg: float = pydantic.Field(default=10.0, ge=-45.0, le=45.0)  # [deg] streak slant from vertical
    rain_color: RGB = (210, 215, 225)  # colour of the streaks

    @property
    def light_direction(self) -> tuple[float, float, float]:
        """Unit vector pointing from the scene towards the sun (world frame, z up)."""
        az, el = math.radians(self.sun_azimuth_deg), math.radians(self.sun_elevation_deg)
        return (math.cos(el) * math.cos(az), math.cos(el) * math.sin(az), math.sin(el))


def weathers_dir(root: Path | None = None) -> Path:
    """The folder of weather presets (``scenarios/weathers``)."""
    return (root or scenarios_dir()) / "weathers"


def weather_files(root: Path | None = None) -> dict[str, Path]:
    """Registered weather names → files, sorted by name."""
    folder = weathers_dir(root)
    return {p.stem: p for p in sorted(folder.glob("*.yaml"))} if folder.is_dir() else {}


def load_weather(ref: str, root: Path | None = None) -> WeatherSpec:
    """A weather by registered name (``clear-noon``) or by the path of a weather YAML file."""
    if ref.endswith((".yaml", ".yml")) or "/" in ref or "\\" in ref:
        path = Path(ref)
        if not path.is_file():
            raise ConfigError(f"weather file not found: {path}")
    else:
        known = weather_files(root)
        if ref not in known:
            raise UnknownNameError(f"unknown weather '{ref}'; known weathers: {', '.join(known) or '(none)'}")
        path = known[ref]
    spec = load_yaml_model(path, WeatherSpec)
    if spec.name != path.stem:
        raise ConfigError(f"{path}: name: weather name '{spec.name}' must match the file name '{path.stem}'")
    return spec


def weathers_for_split(split: str, root: Path | None = None) -> list[str]:
    """Names of the registered weathers of a split (``train`` or ``test``), sorted."""
    if split not in WEATHER_SPLITS:
        raise ConfigError(f"unknown weather split '{split}'; known splits: {', '.join(WEATHER_SPLITS)}")
    return sorted(name for name in weather_files(root) if load_weather(name, root).split == split)
