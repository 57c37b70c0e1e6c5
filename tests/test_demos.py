"""Demonstration sets: format, reuse, resume after a real kill, nested fractions, bad input."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import h5py
import numpy as np
import pytest
import torch

from aco_bench.demos.collect import DemoRequest, collect_demos, demo_set_dir
from aco_bench.demos.dataset import DemoDataset, nested_episode_subset
from aco_bench.demos.store import DatasetError, EpisodeEntry, read_index
from aco_bench.errors import AcoBenchError, ConfigError
from aco_bench.world.camera import CameraConfig

SMALL = CameraConfig(width=64, height=32)


def _request(episodes: int = 2, **kw) -> DemoRequest:
    return DemoRequest("town01-straight", episodes=episodes, camera=SMALL, **kw)


@pytest.fixture(scope="module")
def demo_set(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return collect_demos(_request(2), run_dir=tmp_path_factory.mktemp("runs"), progress=False)


def test_episode_files_hold_clean_labels_and_noisy_actions(demo_set: Path) -> None:
    meta, entries = read_index(demo_set)
    assert [e.file for e in entries] == ["episodes/ep_00000.h5", "episodes/ep_00001.h5"]
    with h5py.File(demo_set / entries[0].file) as f:
        T = f.attrs["transitions"]
        assert f["image"].shape == (T, 32, 64, 3) and f["image"].dtype == np.uint8
        assert f["image"].compression == "gzip" and f["image"].chunks == (1, 32, 64, 3)
        for key in ("speed", "command", "action_clean", "action_executed", "noise_lateral", "ego_pose"):
            assert f[key].shape[0] == T
        for key in ("scenario", "weather", "seed", "expert_hash", "aco_bench_version", "renderer"):
            assert key in f.attrs
        assert f.attrs["renderer"] == "pybullet-tiny"
        noisy = f["noise_lateral"][:] | f["noise_longitudinal"][:]
        clean, executed = f["action_clean"][:], f["action_executed"][:]
        np.testing.assert_array_equal(clean[~noisy], executed[~noisy])  # outside noise they agree
    assert meta["key"]["seed"] == 0 and entries[0].transitions == T


def test_same_request_reuses_and_larger_request_extends(demo_set: Path) -> None:
    run_dir = demo_set.parents[1]
    first = demo_set / "episodes/ep_00000.h5"
    mtime = first.stat().st_mtime_ns
    assert collect_demos(_request(2), run_dir=run_dir, progress=False) == demo_set
    assert first.stat().st_mtime_ns == mtime
    assert demo_set_dir(_request(5), run_dir) == demo_set  # the count is not part of the key
    assert demo_set_dir(_request(2, seed=1), run_dir) != demo_set


def test_dataset_items_and_nested_fractions(demo_set: Path) -> None:
    ds = DemoDataset(demo_set)
    item = ds[len(ds) - 1]
    assert item["image"].shape == (3, 32, 64) and item["action"].shape == (3,)
    assert item["command"].dtype.is_floating_point is False
    entries = [EpisodeEntry(f"e{i}", i, i, "w", int(t), "success", 1.0)
               for i, t in enumerate(np.random.default_rng(0).integers(300, 1200, 50))]
    total = sum(e.transitions for e in entries)
    subsets = [nested_episode_subset(entries, f, seed=3) for f in (0.1, 0.2, 0.4, 1.0)]
    for small, big in zip(subsets, subsets[1:]):
        assert {e.file for e in small} <= {e.file for e in big}
    for f, sub in zip((0.1, 0.2, 0.4, 1.0), subsets):
        got = sum(e.transitions for e in sub) / total
        assert f <= got < f + 0.05
    assert nested_episode_subset(entries, 0.1, seed=3) == subsets[0]  # reproducible
    with pytest.raises(ValueError, match="fraction"):
        nested_episode_subset(entries, 0.0, seed=0)


def test_label_means_per_command(demo_set: Path) -> None:
    ds = DemoDataset(demo_set)
    means = ds.label_means()
    items = [ds[i] for i in range(len(ds))]
    for c, mean in means.items():
        acts = torch.stack([it["action"] for it in items if int(it["command"]) == c])
        np.testing.assert_allclose(mean, acts.mean(0).numpy(), atol=1e-5)
    assert set(means) == {int(it["command"]) for it in items}
    ds.close()


def test_corrupt_file_is_named_or_skipped(demo_set: Path, tmp_path: Path) -> None:
    import shutil

    copy = tmp_path / "set"
    shutil.copytree(demo_set, copy)
    bad = copy / "episodes/ep_00001.h5"
    data = bad.read_bytes()
    bad.write_bytes(data[: len(data) // 3])  # truncated, as by a crash outside aco-bench
    with pytest.raises(DatasetError, match="ep_00001.h5"):
        DemoDataset(copy)
    ds = DemoDataset(copy, skip_corrupt=True)
    assert ds.skipped == ["episodes/ep_00001.h5"] and len(ds) > 0


def test_resume_after_kill(tmp_path: Path) -> None:
    code = ("import sys; from aco_bench.demos.collect import DemoRequest, collect_demos;"
            "from aco_bench.world.camera import CameraConfig;"
            "collect_demos(DemoRequest('town01-straight', episodes=4, camera=CameraConfig(width=64, height=32)),"
            f" run_dir={str(tmp_path)!r}, progress=False)")
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    proc = subprocess.Popen([sys.executable, "-c", code], env=env)
    folder = demo_set_dir(_request(4), tmp_path)
    deadline = time.time() + 240
    while time.time() < deadline and proc.poll() is None:
        _, entries = read_index(folder)
        if len(entries) >= 1:
            break
        time.sleep(0.05)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    _, before = read_index(folder)
    assert 1 <= len(before) < 4, "the kill should land mid-set"
    kept = {e.file: (folder / e.file).stat().st_mtime_ns for e in before}
    collect_demos(_request(4), run_dir=tmp_path, progress=False)
    _, after = read_index(folder)
    assert [e.file for e in after] == [f"episodes/ep_{i:05d}.h5" for i in range(4)]
    assert all((folder / f).stat().st_mtime_ns == m for f, m in kept.items())  # finished ones not redone
    assert not list((folder / "episodes").glob(".*"))
    assert len(DemoDataset(folder)) == sum(e.transitions for e in after)


def test_output_folder_not_writable(tmp_path: Path) -> None:
    blocker = tmp_path / "a-file"
    blocker.write_text("not a folder")
    with pytest.raises(ConfigError, match="not writable"):
        collect_demos(_request(1), out=blocker / "set", progress=False)


@pytest.mark.filterwarnings("ignore::pytest.PytestUnraisableExceptionWarning")  # h5py cannot flush on a full disk
def test_disk_full_discards_partial_episode(tmp_path: Path) -> None:
    mnt = tmp_path / "small"
    mnt.mkdir()
    proc = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=64k", "tmpfs", str(mnt)], capture_output=True)
    if proc.returncode != 0:
        pytest.skip(f"cannot mount a small tmpfs here to fill a disk for real: {proc.stderr.decode().strip()}")
    try:
        with pytest.raises(AcoBenchError, match="disk full while writing ep_00000.h5"):
            collect_demos(_request(1), out=mnt / "set", progress=False)
        assert not list((mnt / "set" / "episodes").iterdir())  # nothing half-written survives
        assert read_index(mnt / "set") == ({}, [])
    finally:
        subprocess.run(["umount", str(mnt)], check=False)


def test_bad_episode_count() -> None:
    with pytest.raises(ConfigError, match="--episodes must be positive"):
        collect_demos(_request(0), progress=False)
