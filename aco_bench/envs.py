"""One entry point that builds the environment for any scenario name.

Every consumer (demonstrations, the episode runner, CILRS evaluation, PPO) builds its environment
here, so a new scenario family only has to register itself in this function. Town scenarios
(registered names or YAML paths) give a :class:`aco_bench.world.env.TownEnv`; ``highway:`` names
give a :class:`aco_bench.highway.env.HighwayEnv`.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym

from aco_bench.world.scenario import Scenario


def make_env(scenario: str | Scenario, **options: Any) -> gym.Env:
    """Build the environment of ``scenario`` with the keyword ``options`` of its family's class
    (for towns: ``camera``, ``renderer``, ``weather``, ``density``, ``cache_dir``, ``render_mode``;
    for highway-env: ``camera``, ``weather``, ``density``, ``render_mode``)."""
    from aco_bench.highway.scenarios import is_highway

    if is_highway(scenario):
        from aco_bench.highway.env import HighwayEnv

        return HighwayEnv(scenario, **options)
    from aco_bench.world.env import TownEnv

    return TownEnv(scenario, **options)
