"""Expert settings: PID gains, target speeds, gaps and the noise schedule, from ``expert/*.yaml``."""

from __future__ import annotations

from pathlib import Path

import pydantic

from aco_bench.config import StrictModel, load_yaml_model
from aco_bench.errors import ConfigError, UnknownNameError
from aco_bench.paths import expert_dir
from aco_bench.utils.io import content_hash

NonNeg = pydantic.NonNegativeFloat
Pos = pydantic.PositiveFloat
Prob = pydantic.confloat(ge=0.0, le=1.0)  # type: ignore[valid-type]


class LateralGains(StrictModel):
    kp: NonNeg  # steer per unit of pure-pursuit wheel angle (normalised), 1 = pure pursuit
    ki: NonNeg
    kd: NonNeg
    lookahead_base_m: Pos
    lookahead_per_mps: NonNeg  # [s]
    lookahead_max_m: Pos


class LongitudinalGains(StrictModel):
    kp: NonNeg  # throttle per m/s of speed error
    ki: NonNeg
    kd: NonNeg
    max_throttle: pydantic.confloat(gt=0.0, le=1.0)  # type: ignore[valid-type]
    coast_band: NonNeg  # [m/s]
    standstill_brake: pydantic.confloat(ge=0.0, le=1.0)  # type: ignore[valid-type]  # brake once stopped


class Speeds(StrictModel):
    cruise_mps: Pos
    limit_factor: pydantic.confloat(gt=0.0, le=1.0)  # type: ignore[valid-type]
    turn_mps: Pos
    comfort_decel: Pos  # [m/s^2]


class Gaps(StrictModel):
    stop_line_m: NonNeg
    min_gap_m: Pos
    headway_s: NonNeg
    pedestrian_m: Pos


class NoiseSchedule(StrictModel):
    lateral_probability: Prob
    longitudinal_probability: Prob
    spike_min_s: Pos
    spike_max_s: Pos
    spike_steer: pydantic.confloat(ge=0.0, le=1.0)  # type: ignore[valid-type]
    spike_speed_scale_mps: Pos
    spike_gap_min_s: NonNeg
    spike_gap_max_s: NonNeg
    longitudinal_throttle: pydantic.confloat(ge=0.0, le=1.0)  # type: ignore[valid-type]

    @pydantic.model_validator(mode="after")
    def _ordered(self) -> "NoiseSchedule":
        if self.spike_max_s < self.spike_min_s or self.spike_gap_max_s < self.spike_gap_min_s:
            raise ValueError("spike_max_s / spike_gap_max_s must not be below their minimum")
        return self


class ExpertSettings(StrictModel):
    """Everything the PID expert and its noise wrapper read."""

    lateral: LateralGains
    longitudinal: LongitudinalGains
    speeds: Speeds
    gaps: Gaps
    noise: NoiseSchedule

    def digest(self) -> str:
        """Content hash of the settings (stored with every demonstration)."""
        return content_hash(self.model_dump(mode="json"))


def load_expert_settings(ref: str = "default") -> ExpertSettings:
    """Load ``expert/<ref>.yaml`` or a YAML path; unknown keys and negative gains are errors."""
    path = Path(ref)
    if not (ref.endswith((".yaml", ".yml")) or path.is_file()):
        known = {p.stem: p for p in sorted(expert_dir().glob("*.yaml"))}
        if ref not in known:
            raise UnknownNameError(f"unknown expert settings '{ref}'; known: {', '.join(known) or '(none)'}")
        path = known[ref]
    elif not path.is_file():
        raise ConfigError(f"expert settings file not found: {path}")
    return load_yaml_model(path, ExpertSettings)
