"""Noise injection as CARLA's data collector does it, as a wrapper around a clean expert.

Each episode independently gets lateral noise (probability 0.2) and longitudinal noise (0.2).
Lateral noise is a sequence of "spikes": the steering is pushed away from the expert's command and
back (a triangular ramp over 0.5–2.5 s), with a peak that shrinks with speed; longitudinal noise
perturbs throttle/brake with the same kind of ramps. The *noisy* action is executed, so the data
shows recoveries; the *clean* action is what the dataset stores as the label.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from aco_bench.expert.settings import NoiseSchedule

DT = 0.1  # [s]


@dataclass(frozen=True)
class ExpertAction:
    """One step of the noisy expert: what was executed, what the clean expert wanted, and flags."""

    executed: np.ndarray  # (3,) float32 steer, throttle, brake
    clean: np.ndarray  # (3,) float32
    lateral_noise: bool  # a lateral spike was active this step
    longitudinal_noise: bool  # a longitudinal perturbation was active this step


class _Spikes:
    """Alternating quiet gaps and triangular spikes, drawn from a seeded RNG."""

    def __init__(self, rng: np.random.Generator, sched: NoiseSchedule):
        self.rng, self.sched = rng, sched
        self._start_gap()

    def _start_gap(self) -> None:
        self.phase = "gap"
        self.t = 0.0
        self.length = float(self.rng.uniform(self.sched.spike_gap_min_s, self.sched.spike_gap_max_s))

    def step(self) -> float:
        """Advance one step; returns the spike shape in [-1, 1] (0 outside spikes)."""
        self.t += DT
        if self.t >= self.length:
            if self.phase == "gap":
                self.phase = "spike"
                self.t = 0.0
                self.length = float(self.rng.uniform(self.sched.spike_min_s, self.sched.spike_max_s))
                self.sign = 1.0 if self.rng.random() < 0.5 else -1.0
            else:
                self._start_gap()
            return 0.0
        if self.phase == "gap":
            return 0.0
        x = self.t / self.length
        return self.sign * (1.0 - abs(2.0 * x - 1.0))  # ramp away and back


class NoisyExpert:
    """Wraps a clean expert with CARLA-style noise; ``reset(seed)`` draws this episode's noise."""

    def __init__(self, expert, schedule: NoiseSchedule):
        self.expert = expert
        self.schedule = schedule
        self.lateral = self.longitudinal = False
        self._lat: _Spikes | None = None
        self._lon: _Spikes | None = None

    def reset(self, seed: int) -> None:
        rng = np.random.default_rng([seed, 0x5EED])
        self.lateral = bool(rng.random() < self.schedule.lateral_probability)
        self.longitudinal = bool(rng.random() < self.schedule.longitudinal_probability)
        self._lat = _Spikes(np.random.default_rng([seed, 1]), self.schedule) if self.lateral else None
        self._lon = _Spikes(np.random.default_rng([seed, 2]), self.schedule) if self.longitudinal else None
        if hasattr(self.expert, "reset"):
            self.expert.reset()

    def act(self, obs: dict) -> ExpertAction:
        clean = np.asarray(self.expert.predict(obs), np.float32)
        executed = clean.copy()
        lat_on = lon_on = False
        speed = float(np.asarray(obs["speed"]).reshape(-1)[0])
        if self._lat is not None:
            shape = self._lat.step()
            if shape != 0.0:
                peak = self.schedule.spike_steer / (1.0 + speed / self.schedule.spike_speed_scale_mps)
                executed[0] = np.clip(clean[0] + peak * shape, -1.0, 1.0)
                lat_on = True
        if self._lon is not None:
            shape = self._lon.step()
            if shape != 0.0:
                amp = self.schedule.longitudinal_throttle * abs(shape)
                if shape > 0:  # surge: extra throttle, no brake
                    executed[1], executed[2] = min(clean[1] + amp, 1.0), 0.0
                else:  # hesitation: throttle cut, light brake
                    executed[1], executed[2] = 0.0, max(clean[2], 0.5 * amp)
                lon_on = True
        return ExpertAction(executed, clean, lat_on, lon_on)

    def predict(self, obs: dict) -> np.ndarray:
        """The executed (noisy) action, for the shared episode runner."""
        return self.act(obs).executed
