"""The ``sim`` pretraining corpus: the noisy expert in generated towns (real SUMO + pybullet)."""

from __future__ import annotations

import numpy as np
import pytest

from aco_bench.errors import ConfigError
from aco_bench.pretrain.corpus import sim_source
from aco_bench.world.corpus import SimDrives, build_town_pool
from aco_bench.world.scenario import load_scenario


def test_town_pool_varies_and_never_holds_the_test_town() -> None:
    pool = build_town_pool(3, seed=0)
    gens = [t.scenario.town.generate for t in pool]
    test_town = load_scenario("town02-navigation").town.generate
    assert test_town not in gens
    assert len({g.layout.kind for g in gens}) == 2  # grid and spider layouts
    assert len({t.scene_seed for t in pool}) == 3  # each town has its own look
    assert all(t.scenario.routes() for t in pool)


def test_labelled_pairs_are_consecutive_frames_with_steering_and_deterministic() -> None:
    src = sim_source("labelled", n_drives=2, seconds=3.0, seed=4, sample_hz=1.0, pair_dt=0.1)
    a = list(src.pairs((24, 48)))
    b = list(SimDrives("labelled", 2, 3.0, seed=4).pairs((24, 48)))
    assert len(a) == len(b) == src.approx_len() == 2 * 30
    assert all(np.array_equal(p.frame, q.frame) and p.steer == q.steer for p, q in zip(a, b))
    assert a[0].frame.shape == (24, 48, 3) and a[0].frame.dtype == np.uint8
    assert np.array_equal(a[0].next_frame, a[1].frame)  # consecutive 10 Hz frames
    assert {p.sequence for p in a} == {0, 1} and all(-1.0 <= p.steer <= 1.0 for p in a)


def test_corpus_role_samples_at_one_hertz_under_all_weathers() -> None:
    src = SimDrives("corpus", 6, 2.0, seed=1)
    pairs = list(src.pairs((24, 48)))
    assert [p.time_s for p in pairs if p.sequence == 0] == [0.0, 1.0]
    assert src.identity()["weathers"] == sorted(src.identity()["weathers"]) and len(src.identity()["weathers"]) == 6
    # drive d is under weather d % 6: six drives show six different skies
    firsts = [next(p.frame for p in pairs if p.sequence == d) for d in range(6)]
    tops = {tuple(np.round(f[:3].reshape(-1, 3).mean(0)).astype(int)) for f in firsts}
    assert len(tops) >= 5


def test_bad_arguments() -> None:
    with pytest.raises(ConfigError, match="pair_dt must be a multiple"):
        SimDrives("labelled", 1, 2.0, pair_dt=0.15)
    with pytest.raises(ConfigError, match="unknown role"):
        SimDrives("video", 1, 2.0)
