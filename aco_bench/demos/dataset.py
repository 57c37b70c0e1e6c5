"""A torch Dataset over a demonstration set, with reproducible, nested fractions.

``DemoDataset(folder, fraction=0.1, seed=0)`` takes a seeded subset of whole *episodes*: the
episodes are shuffled once with ``seed`` (independently of ``fraction``) and the shortest prefix
whose transitions reach ``fraction`` of the total is kept. Because every fraction takes a prefix of
the same order, the 10 % set is inside the 20 % set, which is inside the 40 % set, and so on.
Whole episodes (not frames) are sampled, as in the paper, so the fraction is approximate (it is
reported in :attr:`DemoDataset.transition_fraction`).

Items are dicts: ``image`` (3, H, W) uint8 tensor, ``speed`` () float32 [m/s], ``command`` () int64,
``action`` (3,) float32 clean expert action (steer, throttle, brake).
"""

from __future__ import annotations

from pathlib import Path

import h5py
import numpy as np
import torch
from torch.utils.data import Dataset

from aco_bench.demos.store import DatasetError, EpisodeEntry, check_episode, read_index


def nested_episode_subset(entries: list[EpisodeEntry], fraction: float, seed: int) -> list[EpisodeEntry]:
    """The episodes of a ``fraction`` subset (see the module docstring)."""
    if not 0.0 < fraction <= 1.0:
        raise ValueError(f"fraction must be in (0, 1], got {fraction}")
    order = np.random.default_rng(seed).permutation(len(entries))
    total = sum(e.transitions for e in entries)
    chosen, count = [], 0
    for k in order:
        if count >= fraction * total - 1e-9 and chosen:
            break
        chosen.append(entries[int(k)])
        count += entries[int(k)].transitions
    return chosen


class DemoDataset(Dataset):
    """Frames of a demonstration set (see the module docstring); ``skip_corrupt=True`` skips
    unreadable episode files instead of refusing the set (they are listed in ``skipped``)."""

    def __init__(self, folder: str | Path, fraction: float = 1.0, seed: int = 0, skip_corrupt: bool = False):
        self.folder = Path(folder)
        _, entries = read_index(self.folder)
        if not entries:
            raise DatasetError(f"{self.folder}: no demonstrations (missing or empty index.json)")
        good, self.skipped = [], []
        for e in entries:
            try:
                n = check_episode(self.folder / e.file)
                if n != e.transitions:
                    raise DatasetError(f"{self.folder / e.file}: {n} transitions, the index says {e.transitions}")
                good.append(e)
            except DatasetError:
                if not skip_corrupt:
                    raise
                self.skipped.append(e.file)
        if not good:
            raise DatasetError(f"{self.folder}: every episode file is corrupt")
        self.episodes = nested_episode_subset(good, fraction, seed)
        self.transition_fraction = sum(e.transitions for e in self.episodes) / sum(e.transitions for e in good)
        self._starts = np.cumsum([0] + [e.transitions for e in self.episodes])
        self._files: dict[int, h5py.File] = {}  # opened lazily, per process (DataLoader workers)

    def __len__(self) -> int:
        return int(self._starts[-1])

    def _file(self, k: int) -> h5py.File:
        f = self._files.get(k)
        if f is None:
            f = h5py.File(self.folder / self.episodes[k].file, "r")
            self._files[k] = f
        return f

    def episode_start(self, k: int) -> int:
        """Flat index of the first frame of episode ``k`` of this subset."""
        return int(self._starts[k])

    def locate(self, index: int) -> tuple[int, int]:
        """(episode number in this subset, frame within it) of a flat index."""
        if not 0 <= index < len(self):
            raise IndexError(index)
        k = int(np.searchsorted(self._starts, index, side="right") - 1)
        return k, int(index - self._starts[k])

    def __getitem__(self, index: int) -> dict[str, torch.Tensor]:
        k, t = self.locate(index)
        f = self._file(k)
        return {
            "image": torch.from_numpy(np.ascontiguousarray(f["image"][t].transpose(2, 0, 1))),
            "speed": torch.tensor(float(f["speed"][t]), dtype=torch.float32),
            "command": torch.tensor(int(f["command"][t]), dtype=torch.int64),
            "action": torch.from_numpy(np.asarray(f["action_clean"][t], np.float32)),
        }

    def episode_arrays(self, k: int, *names: str) -> tuple[np.ndarray, ...]:
        """Whole datasets ``names`` (e.g. ``"speed"``, ``"action_clean"``) of episode ``k``, in order."""
        f = self._file(k)
        return tuple(f[n][:] for n in names)

    def label_means(self) -> dict[int, np.ndarray]:
        """Mean clean action (steer, throttle, brake), shape (3,), per command present in the subset."""
        sums: dict[int, np.ndarray] = {}
        counts: dict[int, int] = {}
        for k in range(len(self.episodes)):
            cmd, act = self.episode_arrays(k, "command", "action_clean")
            cmd, act = cmd.astype(int), act.astype(np.float64)
            for c in np.unique(cmd):
                sel = cmd == c
                sums[int(c)] = sums.get(int(c), 0.0) + act[sel].sum(axis=0)
                counts[int(c)] = counts.get(int(c), 0) + int(sel.sum())
        return {c: (sums[c] / counts[c]).astype(np.float32) for c in sorted(sums)}

    def __getstate__(self) -> dict:  # h5py handles do not cross process boundaries
        state = dict(self.__dict__)
        state["_files"] = {}
        return state

    def close(self) -> None:
        for f in self._files.values():
            f.close()
        self._files.clear()
