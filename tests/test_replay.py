"""Replays: a failed episode (a policy that steers off the road) becomes a rerun ``.rrd`` that the
rerun tools read back with the expected entities; ``aco-bench replay`` lists, saves and refuses."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from aco_bench.envs import make_env
from aco_bench.evaluate.runner import evaluate_suite
from aco_bench.replay.record import RERUN_VERSION, episode_file
from aco_bench.results.store import ResultsStore
from aco_bench.world.camera import CameraConfig

RERUN = Path(sys.executable).with_name("rerun")
EXPECTED = {"/camera", "/map/lanes", "/map/route", "/map/goal", "/map/ego", "/map/ego/trajectory",
            "/map/vehicles", "/map/pedestrians", "/series/speed", "/series/steer", "/series/throttle",
            "/series/brake", "/series/command", "/events", "/episode"}


class OffRoad:
    """Full right lock at part throttle: leaves the road within a few seconds."""

    def predict(self, obs: dict) -> np.ndarray:
        return np.array([1.0, 0.6, 0.0], dtype=np.float32)


class Stand:
    """Never moves (a failure by timeout / stuck)."""

    def predict(self, obs: dict) -> np.ndarray:
        return np.array([0.0, 0.0, 1.0], dtype=np.float32)


@pytest.fixture(scope="module")
def recorded(tmp_path_factory):
    """Two episodes of town02-straight: route 0 off-road (failed, recorded), route 1 with ``record='none'``."""
    root = tmp_path_factory.mktemp("replay")
    folder = root / "runs" / "replays" / "testrun"
    env = make_env("town02-straight", camera=CameraConfig(width=96, height=48))
    try:
        records = evaluate_suite(env, OffRoad(), seed=0, routes=(0,), record_to=folder)
        skipped = evaluate_suite(env, OffRoad(), seed=0, routes=(1,), record_to=folder, record="none")
    finally:
        env.close()
    return root, folder, records + skipped


def _rrd_print(path: Path) -> str:
    proc = subprocess.run([str(RERUN), "rrd", "print", str(path)], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr[-2000:]
    return proc.stdout + proc.stderr


def test_failed_episode_is_written_and_reads_back(recorded) -> None:
    _, folder, records = recorded
    rec = records[0]
    assert not rec.success and rec.cause in ("off_road", "off_route", "opposite_lane", "collision_vehicle")
    path = episode_file(folder, rec.scenario, rec.route_index, rec.seed)
    assert path.is_file() and not list(folder.glob(".*tmp*"))  # atomic: no temporary left
    assert not episode_file(folder, records[1].scenario, 1, records[1].seed).exists()  # record='none'
    verify = subprocess.run([str(RERUN), "rrd", "verify", str(path)], capture_output=True, text=True, timeout=120)
    assert verify.returncode == 0, verify.stderr
    out = _rrd_print(path)
    entities = set(re.findall(r" - (/[\w/]+) - data columns", out))
    assert EXPECTED <= entities, EXPECTED - entities
    assert f'"testrun/{path.stem}"' in out  # the recording id: one per episode
    assert "/__properties/aco_bench" in entities and "rerun_version" in out
    stats = subprocess.run([str(RERUN), "rrd", "stats", str(path)], capture_output=True, text=True, timeout=120)
    assert stats.returncode == 0
    import rerun

    assert rerun.__version__ == RERUN_VERSION


def _cli(*args: str, **kw) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "aco_bench", *args], capture_output=True, text=True, timeout=300,
                          **kw)


def test_replay_cli_lists_saves_and_refuses(recorded, tmp_path: Path) -> None:
    root, folder, records = recorded
    store = ResultsStore(root / "runs" / "results.sqlite")
    store.start_run("testrun", task="il", encoder="random", seed=0, profile="smoke", freeze=False, config={},
                    il_fraction=1.0)
    ok = records[1].__class__(**{**records[1].as_dict(), "success": True, "cause": "success"})
    store.finish_run("testrun", [records[0], ok], renderer="pybullet-tiny", timings={})
    run_dir = str(root / "runs")
    listing = _cli("replay", "testrun", "--run-dir", run_dir)
    assert listing.returncode == 0, listing.stderr
    assert "episode 0" in listing.stdout and records[0].cause in listing.stdout and "episode 1" not in listing.stdout
    out = tmp_path / "ep0.rrd"
    saved = _cli("replay", "test", "--episode", "0", "--save", str(out), "--run-dir", run_dir)  # a key prefix
    assert saved.returncode == 0, saved.stderr
    assert out.read_bytes() == episode_file(folder, records[0].scenario, 0, records[0].seed).read_bytes()
    refused = _cli("replay", "testrun", "--episode", "1", "--save", str(tmp_path / "x.rrd"), "--run-dir", run_dir)
    assert refused.returncode == 2 and "succeeded" in refused.stderr and "--record all" in refused.stderr
    missing = _cli("replay", "nosuchrun", "--run-dir", run_dir)
    assert missing.returncode == 2 and "nosuchrun" in missing.stderr
