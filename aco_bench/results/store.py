"""An embedded SQLite database of runs and evaluation episodes (default ``runs/results.sqlite``).

A run is inserted as ``running`` when it starts; its episodes and its ``finished`` status are
written in one transaction at the end, so a killed run never looks finished (it stays
``running``, or ``interrupted`` when stopped with Ctrl-C). Runs are keyed by a content hash of
everything that produced them, so an identical command finds and reuses a finished run.
"""

from __future__ import annotations

import json
import os
import sqlite3
import time
from contextlib import closing
from pathlib import Path
from typing import Any, Iterable

from aco_bench.errors import ConfigError
from aco_bench.evaluate.runner import EpisodeRecord
from aco_bench.paths import run_root

SCHEMA = """
CREATE TABLE IF NOT EXISTS runs (
    run_key TEXT PRIMARY KEY,
    task TEXT NOT NULL,             -- il | rl
    encoder TEXT NOT NULL,
    encoder_hash TEXT,
    il_fraction REAL,
    seed INTEGER NOT NULL,
    profile TEXT NOT NULL,
    freeze INTEGER NOT NULL,
    scenario TEXT,
    status TEXT NOT NULL,           -- running | finished | interrupted | failed
    config TEXT NOT NULL,           -- JSON
    code_version TEXT,
    renderer TEXT,
    device TEXT,
    timings TEXT,                   -- JSON, seconds per stage
    error TEXT,
    started_at REAL,
    finished_at REAL
);
CREATE TABLE IF NOT EXISTS episodes (
    run_key TEXT NOT NULL REFERENCES runs(run_key),
    idx INTEGER NOT NULL,
    scenario TEXT, route_index INTEGER, weather TEXT, seed INTEGER,
    success INTEGER, route_completion REAL, cause TEXT, infractions TEXT,
    at_fault_collisions INTEGER, distance_m REAL, duration_s REAL, steps INTEGER, error TEXT,
    PRIMARY KEY (run_key, idx)
);
CREATE TABLE IF NOT EXISTS curves (
    run_key TEXT NOT NULL REFERENCES runs(run_key),
    env_steps INTEGER NOT NULL,
    route_completion REAL, success_rate REAL,
    PRIMARY KEY (run_key, env_steps)
);
"""

RUN_COLUMNS = ("run_key", "task", "encoder", "encoder_hash", "il_fraction", "seed", "profile", "freeze", "scenario",
               "status", "config", "code_version", "renderer", "device", "timings", "error", "started_at",
               "finished_at")


def default_store_path(run_dir: str | os.PathLike[str] | None = None) -> Path:
    return run_root(run_dir) / "results.sqlite"


class ResultsStore:
    """Thin, transactional access to the results database."""

    def __init__(self, path: str | os.PathLike[str]):
        self.path = Path(path)
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            with closing(self._connect()) as con, con:
                con.executescript(SCHEMA)
        except (OSError, sqlite3.Error) as exc:
            raise ConfigError(f"cannot open the results store {self.path}: {exc}") from None

    def _connect(self) -> sqlite3.Connection:
        con = sqlite3.connect(self.path, timeout=30.0)
        con.row_factory = sqlite3.Row
        return con

    # ------------------------------------------------------------------ writing
    def start_run(self, run_key: str, *, task: str, encoder: str, seed: int, profile: str, freeze: bool,
                  config: dict[str, Any], il_fraction: float | None = None, scenario: str | None = None,
                  encoder_hash: str | None = None, code_version: str | None = None, device: str | None = None) -> None:
        """Insert (or restart) a run as ``running``; its old episodes are dropped."""
        with closing(self._connect()) as con, con:
            con.execute("DELETE FROM episodes WHERE run_key = ?", (run_key,))
            con.execute("DELETE FROM curves WHERE run_key = ?", (run_key,))
            con.execute(
                "INSERT OR REPLACE INTO runs (run_key, task, encoder, encoder_hash, il_fraction, seed, profile, freeze,"
                " scenario, status, config, code_version, device, started_at) VALUES (?,?,?,?,?,?,?,?,?,?,?,?,?,?)",
                (run_key, task, encoder, encoder_hash, il_fraction, seed, profile, int(freeze), scenario, "running",
                 json.dumps(config, sort_keys=True, default=str), code_version, device, time.time()))

    def finish_run(self, run_key: str, episodes: Iterable[EpisodeRecord], *, renderer: str | None,
                   timings: dict[str, float], curves: Iterable[tuple[int, float, float]] = ()) -> None:
        """Write the episodes, curve points and the ``finished`` status in one transaction."""
        with closing(self._connect()) as con, con:
            for i, r in enumerate(episodes):
                con.execute(
                    "INSERT INTO episodes VALUES (?,?,?,?,?,?,?,?,?,?,?,?,?,?,?)",
                    (run_key, i, r.scenario, r.route_index, r.weather, r.seed, int(r.success), r.route_completion,
                     r.cause, json.dumps(r.infractions, sort_keys=True), r.at_fault_collisions, r.distance_m,
                     r.duration_s, r.steps, r.error))
            for steps, rc, sr in curves:
                con.execute("INSERT OR REPLACE INTO curves VALUES (?,?,?,?)", (run_key, int(steps), rc, sr))
            con.execute("UPDATE runs SET status='finished', renderer=?, timings=?, finished_at=? WHERE run_key=?",
                        (renderer, json.dumps(timings, sort_keys=True), time.time(), run_key))

    def add_curve_points(self, run_key: str, points: Iterable[tuple[int, float, float]]) -> None:
        """Write (or overwrite) learning-curve points ``(env_steps, route_completion, success_rate)``
        of a running run, in one transaction (PPO writes one at each evaluation)."""
        with closing(self._connect()) as con, con:
            for steps, rc, sr in points:
                con.execute("INSERT OR REPLACE INTO curves VALUES (?,?,?,?)", (run_key, int(steps), rc, sr))

    def mark(self, run_key: str, status: str, error: str | None = None) -> None:
        """Set a run's status (``interrupted`` / ``failed``) with an optional error text."""
        with closing(self._connect()) as con, con:
            con.execute("UPDATE runs SET status=?, error=? WHERE run_key=?", (status, error, run_key))

    # ------------------------------------------------------------------ reading
    def run(self, run_key: str) -> dict[str, Any] | None:
        with closing(self._connect()) as con:
            row = con.execute("SELECT * FROM runs WHERE run_key = ?", (run_key,)).fetchone()
        return dict(row) if row else None

    def runs(self, **where: Any) -> list[dict[str, Any]]:
        """Runs matching every ``column=value`` given (None values are ignored)."""
        clauses = [(k, v) for k, v in where.items() if v is not None]
        for k, _ in clauses:
            if k not in RUN_COLUMNS:
                raise ValueError(f"unknown run column '{k}'")
        sql = "SELECT * FROM runs" + (" WHERE " + " AND ".join(f"{k} = ?" for k, _ in clauses) if clauses else "")
        with closing(self._connect()) as con:
            return [dict(r) for r in con.execute(sql + " ORDER BY started_at", [v for _, v in clauses])]

    def episodes(self, run_key: str) -> list[dict[str, Any]]:
        with closing(self._connect()) as con:
            rows = con.execute("SELECT * FROM episodes WHERE run_key = ? ORDER BY idx", (run_key,)).fetchall()
        out = []
        for r in rows:
            d = dict(r)
            d["infractions"] = json.loads(d["infractions"] or "{}")
            d["success"] = bool(d["success"])
            out.append(d)
        return out

    def curves(self, run_key: str) -> list[dict[str, Any]]:
        with closing(self._connect()) as con:
            return [dict(r) for r in con.execute(
                "SELECT * FROM curves WHERE run_key = ? ORDER BY env_steps", (run_key,))]
