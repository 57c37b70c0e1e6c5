"""Frame corpora: the pair-source seam, the synthetic drives, DIR (videos and image sequences),
materialisation (hidden ground truth kept apart), and the sim placeholder."""

from __future__ import annotations

from pathlib import Path
from typing import Any, Iterator

import cv2
import numpy as np
import pytest

from aco_bench.errors import AcoBenchError, ConfigError
from aco_bench.pretrain.corpus import DirCorpus, FramePair, PairSource, fit_frame, materialise, sim_source
from aco_bench.pretrain.profiles import get_profile
from aco_bench.pretrain.run import make_pair_source
from aco_bench.pretrain.synthetic import SyntheticDrives


class CountingSource:
    """A minimal PairSource (what the world/expert will provide for ``sim``) that counts its passes."""

    kind = "counting"

    def __init__(self, n: int, with_steer: bool) -> None:
        self.n, self.with_steer, self.passes = n, with_steer, 0

    def identity(self) -> dict[str, Any]:
        return {"kind": self.kind, "n": self.n, "with_steer": self.with_steer}

    def approx_len(self) -> int:
        return self.n

    def pairs(self, size: tuple[int, int]) -> Iterator[FramePair]:
        self.passes += 1
        for i in range(self.n):
            frame = np.full(size + (3,), i, np.uint8)
            yield FramePair(frame, frame + 1, sequence=i // 3, time_s=float(i), steer=(i / self.n - 0.5) if self.with_steer else None)


def test_counting_source_satisfies_the_protocol() -> None:
    assert isinstance(CountingSource(1, True), PairSource)
    assert isinstance(SyntheticDrives("corpus", 1, 2.0), PairSource)


def test_materialise_reuses_and_keeps_corpus_truth_hidden(tmp_path: Path) -> None:
    src = CountingSource(7, with_steer=True)
    corpus = materialise(src, (8, 16), tmp_path, "corpus", progress=False)
    assert src.passes == 1 and len(corpus) == 7
    assert corpus.steer is None  # pretraining cannot see it
    assert np.allclose(corpus.hidden_steer(), [(i / 7 - 0.5) for i in range(7)])
    assert corpus.frames.shape == (7, 8, 16, 3) and int(corpus.next_frames[4, 0, 0, 0]) == 5
    assert list(corpus.sequence) == [0, 0, 0, 1, 1, 1, 2]
    again = materialise(src, (8, 16), tmp_path, "corpus", progress=False)
    assert src.passes == 1 and again.directory == corpus.directory
    labelled = materialise(src, (8, 16), tmp_path, "labelled", progress=False)
    assert labelled.steer is not None and labelled.directory != corpus.directory
    with pytest.raises(AcoBenchError, match="needs ground-truth steering"):
        materialise(CountingSource(3, with_steer=False), (8, 16), tmp_path, "labelled", progress=False)
    assert not list(tmp_path.glob(".*.tmp"))  # no half-written folders left behind


def test_synthetic_drives_are_deterministic_and_roles_do_not_share_drives() -> None:
    a = list(SyntheticDrives("corpus", 2, 3.0, seed=1).pairs((32, 64)))
    b = list(SyntheticDrives("corpus", 2, 3.0, seed=1).pairs((32, 64)))
    c = list(SyntheticDrives("labelled", 1, 3.0, seed=1).pairs((32, 64)))
    assert len(a) == 6 and len(c) == 30  # 1 Hz samples vs every 10 Hz pair
    assert all(np.array_equal(x.frame, y.frame) and x.steer == y.steer for x, y in zip(a, b))
    assert not np.array_equal(a[0].frame, c[0].frame)
    assert all(p.frame.shape == (32, 64, 3) and p.frame.dtype == np.uint8 for p in a + c)
    assert all(-1 <= p.steer <= 1 for p in a + c)
    assert np.array_equal(c[0].next_frame, c[1].frame)  # labelled pairs are consecutive frames


def _write_video(path: Path, n: int, fps: float) -> None:
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), fps, (64, 48))
    assert writer.isOpened()
    for i in range(n):
        writer.write(np.full((48, 64, 3), 5 * i, np.uint8))  # brightness encodes the frame index
    writer.release()


def test_dir_corpus_samples_videos_at_1_fps_with_the_next_frame(tmp_path: Path) -> None:
    _write_video(tmp_path / "drive.avi", n=36, fps=10.0)
    corpus = DirCorpus(tmp_path)
    pairs = list(corpus.pairs((24, 32)))
    assert [p.time_s for p in pairs] == [0.0, 1.0, 2.0, 3.0]
    for k, p in enumerate(pairs):
        assert abs(int(p.frame.mean()) - 5 * 10 * k) <= 3 and abs(int(p.next_frame.mean()) - 5 * (10 * k + 1)) <= 3
        assert p.steer is None and p.frame.shape == (24, 32, 3)
    assert corpus.identity()["n_files"] == 1


def test_dir_corpus_reads_image_sequences(tmp_path: Path) -> None:
    for seq in ("a", "b"):
        (tmp_path / seq).mkdir()
        for i in range(25):
            cv2.imwrite(str(tmp_path / seq / f"{i:04d}.png"), np.full((30, 40, 3), 4 * i, np.uint8))
    pairs = list(DirCorpus(tmp_path, image_fps=10).pairs((24, 32)))
    assert len(pairs) == 6 and sorted({p.sequence for p in pairs}) == [0, 1]
    assert [int(p.frame.mean()) for p in pairs[:3]] == [0, 40, 80]
    assert [int(p.next_frame.mean()) for p in pairs[:3]] == [4, 44, 84]


def test_dir_corpus_errors(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match="does not exist"):
        DirCorpus(tmp_path / "missing")
    (tmp_path / "notes.txt").write_text("no frames here")
    with pytest.raises(ConfigError, match="holds no videos"):
        DirCorpus(tmp_path)
    prof = get_profile("smoke")
    _write_video(tmp_path / "v.avi", 12, 10.0)
    with pytest.raises(ConfigError, match="needs ground-truth steering"):
        make_pair_source(str(tmp_path), "labelled", prof, 0)
    with pytest.raises(ConfigError, match="not 'synthetic', 'sim' or an existing folder"):
        make_pair_source(str(tmp_path / "nope"), "corpus", prof, 0)


def test_sim_source_is_the_world_corpus_and_profiles_reach_it() -> None:
    from aco_bench.world.corpus import SimDrives

    src = sim_source("corpus", n_drives=3, seconds=12.0, seed=0, sample_hz=1.0, pair_dt=0.1)
    assert isinstance(src, SimDrives) and src.kind == "sim" and src.approx_len() == 3 * 12
    prof = get_profile("smoke")
    made = make_pair_source("sim", "labelled", prof, 5)
    assert made.identity()["n_drives"] == prof.labelled_drives and made.identity()["seed"] == 5


def test_fit_frame_centre_crops_to_the_aspect() -> None:
    img = np.zeros((100, 400, 3), np.uint8)
    img[:, 150:250] = 255  # a bright centre band that survives a centre crop
    out = fit_frame(img, (50, 100))
    assert out.shape == (50, 100, 3) and out[:, 50].mean() == 255 and out[:, 0].mean() == 0
