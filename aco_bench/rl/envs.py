"""The vectorised training environments: one SUMO (and pybullet) per process.

Every environment is built by :func:`aco_bench.envs.make_env`, then wrapped: the policy's
observation keys only (:data:`~aco_bench.rl.features.POLICY_KEYS`), the policy's action
parametrisation (:mod:`aco_bench.rl.actions`) and SB3's ``Monitor`` (episode return and length,
plus the final ``route_completion``). Training always runs in ``SubprocVecEnv`` workers, even for
one environment: libsumo is one simulation per process, and the main process holds the
evaluation environment.
"""

from __future__ import annotations

import functools
import os
import warnings
from typing import Callable

import gymnasium as gym
from stable_baselines3.common.monitor import Monitor
from stable_baselines3.common.vec_env import SubprocVecEnv, VecEnv

from aco_bench.envs import make_env
from aco_bench.errors import ConfigError
from aco_bench.rl.actions import PolicyAction
from aco_bench.rl.features import POLICY_KEYS
from aco_bench.world.camera import CameraConfig


def cpu_count() -> int:
    """CPUs this process may run on."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not Linux
        return os.cpu_count() or 1


def cap_envs(n_envs: int) -> int:
    """``n_envs`` if the machine has that many CPUs, else the CPU count with a warning saying so."""
    if n_envs < 1:
        raise ConfigError(f"--envs must be at least 1, got {n_envs}")
    cpus = cpu_count()
    if n_envs > cpus:
        warnings.warn(f"--envs {n_envs} is above the {cpus} CPUs of this machine; using {cpus} environments "
                      f"(one SUMO process each)", UserWarning, stacklevel=2)
        return cpus
    return n_envs


def build_policy_env(scenario: str, camera: CameraConfig, density: str | None, action: str) -> gym.Env:
    """One training environment as PPO sees it (runs inside a worker process)."""
    env = make_env(scenario, camera=camera, density=density)
    env = gym.wrappers.FilterObservation(env, list(POLICY_KEYS))
    env = PolicyAction(env, action)
    return Monitor(env, info_keywords=("route_completion",))


def make_vec_env(scenario: str, camera: CameraConfig, density: str | None, action: str, n_envs: int) -> VecEnv:
    """``n_envs`` environments in ``SubprocVecEnv`` worker processes (forkserver: clean children)."""
    fn: Callable[[], gym.Env] = functools.partial(build_policy_env, scenario, camera, density, action)
    return SubprocVecEnv([fn] * n_envs)
