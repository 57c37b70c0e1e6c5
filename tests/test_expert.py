"""The PID expert and its noise wrapper, on real SUMO (state-only world for speed)."""

from __future__ import annotations

from pathlib import Path

import libsumo
import numpy as np
import pytest

from aco_bench.errors import ConfigError
from aco_bench.expert import NoisyExpert, PIDExpert, load_expert_settings
from aco_bench.world.env import STATE_INDEX as I, TownEnv


def _drive(env: TownEnv, policy, seed: int, route: int, max_steps: int = 4000, each=None):
    obs, _ = env.reset(seed=seed, options={"route": route})
    if hasattr(policy, "reset"):
        policy.reset() if not isinstance(policy, NoisyExpert) else policy.reset(seed)
    info = {}
    for step in range(max_steps):
        if each is not None:
            each(step, env)
        obs, _, term, trunc, info = env.step(policy.predict(obs))
        if term or trunc:
            break
    return info


@pytest.mark.parametrize("scenario,route", [("town01-straight", 3), ("town01-one-turn", 5), ("town02-one-turn", 7)])
def test_expert_reaches_the_goal(scenario: str, route: int) -> None:
    env = TownEnv(scenario, camera=None)
    try:
        info = _drive(env, PIDExpert(load_expert_settings(), env), seed=0, route=route)
    finally:
        env.close()
    assert info["cause"] == "success"
    assert all(v == 0 for v in info["infractions"].values()), info["infractions"]


def test_expert_stops_at_red_and_goes_on_green() -> None:
    env = TownEnv("town01-navigation", camera=None)
    try:
        for k in range(len(env.route_specs)):
            env.reset(seed=0, options={"route": k})
            if env.route.lights and env.route.lights[0].s - env.route.start_s < 150.0:
                break
        light = env.route.lights[0]
        expert = PIDExpert(load_expert_settings(), env)
        obs, _ = env.reset(seed=0, options={"route": k})
        n = len(libsumo.trafficlight.getRedYellowGreenState(light.tls_id))
        stopped_at = None
        for step in range(1500):
            libsumo.trafficlight.setRedYellowGreenState(light.tls_id, ("r" if step < 500 else "G") * n)
            action = expert.predict(obs)
            obs, _, term, trunc, info = env.step(action)
            if step == 499:
                stopped_at = (env.ego.speed, light.s - env.route_s - 2.25)  # speed, bumper-to-line gap
                held = action.copy()
            if term or trunc:
                break
    finally:
        env.close()
    speed, gap = stopped_at
    assert speed < 0.05 and 0.0 < gap < 3.0, stopped_at
    # Standing at the red light, the expert neither accelerates nor holds the brake (standstill_brake 0:
    # the ego cannot roll), and the ego stays put.
    assert held[1] == 0.0 and held[2] == 0.0, held
    assert info["cause"] == "success" and info["infractions"]["red_light"] == 0


def test_noise_wrapper_executes_noisy_records_clean() -> None:
    settings = load_expert_settings()
    always = settings.noise.model_copy(update={"lateral_probability": 1.0, "longitudinal_probability": 1.0})
    env = TownEnv("town01-straight", camera=None)
    try:
        noisy = NoisyExpert(PIDExpert(settings, env), always)
        twin = PIDExpert(settings, env)  # a clean expert fed the same observations in lockstep
        obs, _ = env.reset(seed=1, options={"route": 0})
        noisy.reset(1)
        twin.reset()
        lat = lon = differs = 0
        for _ in range(600):
            step = noisy.act(obs)
            np.testing.assert_array_equal(step.clean, twin.predict(obs))
            lat += step.lateral_noise
            lon += step.longitudinal_noise
            differs += not np.array_equal(step.executed, step.clean)
            assert step.lateral_noise or step.executed[0] == step.clean[0]
            obs, _, term, trunc, info = env.step(step.executed)
            np.testing.assert_array_equal(info["applied_action"], np.clip(step.executed, [-1, 0, 0], [1, 1, 1]))
            if term or trunc:
                break
    finally:
        env.close()
    assert lat > 10 and lon > 10 and differs >= max(lat, lon)


def test_noise_schedule_statistics() -> None:
    settings = load_expert_settings()
    wrapper = NoisyExpert(None, settings.noise)
    lateral = longitudinal = 0
    for seed in range(400):
        wrapper.reset(seed)
        lateral += wrapper.lateral
        longitudinal += wrapper.longitudinal
    # Binomial(400, 0.2): mean 80, sd 8 -> a 4-sd band.
    assert 48 <= lateral <= 112 and 48 <= longitudinal <= 112
    # Spike lengths within 0.5-2.5 s.
    from aco_bench.expert.noise import _Spikes

    spikes = _Spikes(np.random.default_rng(0), settings.noise)
    lengths, run = [], 0
    for _ in range(20000):
        if spikes.step() != 0.0:
            run += 1
        elif run:
            lengths.append(run * 0.1)
            run = 0
    assert lengths and 0.3 <= min(lengths) and max(lengths) <= 2.5 + 1e-6


@pytest.mark.parametrize("patch,expected", [
    (("lateral:\n", "lateral:\n  kpp: 1.0\n"), r"lateral\.kpp: unknown field"),
    (("kp: 0.35", "kp: -0.35"), r"longitudinal\.kp: Input should be greater than or equal to 0"),
])
def test_bad_expert_yaml(tmp_path: Path, patch: tuple[str, str], expected: str) -> None:
    from aco_bench.paths import expert_dir

    text = (expert_dir() / "default.yaml").read_text().replace(*patch, 1)
    path = tmp_path / "bad.yaml"
    path.write_text(text)
    with pytest.raises(ConfigError, match=expected):
        load_expert_settings(str(path))
