"""Run a sweep: shared artefacts first, then one job per cell on a backend.

1. **Plan**: expand encoders × fractions × seeds into cells; cells with a finished run of the current
   recipe in the results store are skipped (a sweep is resumable; a killed one loses at most the cells
   that were in flight, which stay ``running`` / ``interrupted`` in the store and run again).
2. **Shared artefacts**, once, before any cell: the demonstrations of the profile and the pretrained
   weights of ``aco`` / ``moco`` / ``autoencoder`` (content-hashed under the run directory, so every
   cell reuses them instead of building them concurrently).
3. **Cells**: ``local`` runs them in-process (``workers=1``) or on a process pool (spawned processes,
   one cell per process: libsumo is one simulation per process); ``ray`` submits each as a Ray task
   with ``num_cpus`` / ``num_gpus`` resources to an existing cluster (``address``) or to a Ray instance
   already initialised in this process. On a multi-node cluster the run directory must be on a
   filesystem every node sees (the store is SQLite: one writer at a time, 30 s lock timeout).
"""

from __future__ import annotations

import os
import socket
import time
import traceback
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable
from urllib.parse import urlparse

from aco_bench.errors import AcoBenchError, ConfigError
from aco_bench.paths import run_root
from aco_bench.results.store import ResultsStore, default_store_path
from aco_bench.sweep.cells import Cell, finished_run

BACKENDS = ("local", "ray")


@dataclass(frozen=True)
class SweepRequest:
    cells: tuple[Cell, ...]
    backend: str = "local"
    workers: int = 1  # local: processes; ray: ignored (the cluster schedules by resources)
    address: str | None = None  # ray: cluster address (host:port, ray://host:port, auto)
    cpus_per_task: float = 1.0  # ray resources per cell
    gpus_per_task: float = 0.0
    device: str = "auto"
    threads_per_cell: int = 1  # torch / OpenMP threads in each cell
    record: str | None = None  # replay policy of the evaluations (failed | all | none; default failed)
    run_dir: str | os.PathLike[str] | None = None
    store: str | os.PathLike[str] | None = None


@dataclass(frozen=True)
class CellOutcome:
    cell: Cell
    status: str  # skipped | done | failed
    run_key: str | None = None
    metrics: dict[str, Any] = field(default_factory=dict)  # success_rate, route_completion, episodes
    error: str | None = None
    wall_s: float = 0.0


@dataclass(frozen=True)
class SweepResult:
    outcomes: tuple[CellOutcome, ...]
    prepare_s: float

    @property
    def failed(self) -> list[CellOutcome]:
        return [o for o in self.outcomes if o.status == "failed"]


# ---------------------------------------------------------------------------- the jobs
def prepare_artefacts(cells: list[dict[str, Any]], device: str, run_dir: str, progress: bool = False) -> float:
    """Build what cells share (demonstrations, pretrained encoder weights) once; returns seconds."""
    t0 = time.perf_counter()
    from aco_bench.il.run import ensure_encoder_weights

    seen: set[tuple] = set()
    for c in cells:
        if c["task"] == "il":
            from aco_bench.demos.collect import DemoRequest, collect_demos
            from aco_bench.il.profiles import get_il_profile

            profile = get_il_profile(c["profile"])
            demo_key = ("demos", c["profile"], c["scenario"])
            if demo_key not in seen:
                seen.add(demo_key)
                collect_demos(DemoRequest(c["scenario"] or profile.demo_scenario, episodes=profile.demo_episodes,
                                          camera=profile.camera), run_dir=run_dir, progress=progress)
        else:
            from aco_bench.rl.profiles import get_rl_profile

            profile = get_rl_profile(c["profile"])  # type: ignore[assignment]
        enc_key = ("encoder", c["encoder"], profile.arch, profile.pretrain_profile)
        if enc_key not in seen:
            seen.add(enc_key)
            ensure_encoder_weights(c["encoder"], profile, device, Path(run_dir), progress)
    return time.perf_counter() - t0


def run_cell(cell: dict[str, Any], device: str, run_dir: str, store: str, record: str | None,
             threads: int = 1) -> dict[str, Any]:
    """Run one cell (a dict of :class:`Cell`) to the end; returns ``{run_key, reused, metrics}``."""
    import torch

    from aco_bench.replay.record import set_record_policy

    if record is not None:
        set_record_policy(record)
    torch.set_num_threads(max(1, int(threads)))
    if cell["task"] == "il":
        from aco_bench.il.run import ILRunRequest, run_il

        res = run_il(ILRunRequest(encoder=cell["encoder"], il_fraction=float(cell["il_fraction"]),
                                  seeds=(int(cell["seed"]),), profile=cell["profile"], scenario=cell["scenario"],
                                  device=device, freeze=bool(cell["freeze"]), run_dir=run_dir, store=store,
                                  progress=False))
    else:
        run_rl, RLRunRequest = _rl_entry_point()
        res = run_rl(RLRunRequest(encoder=cell["encoder"], seeds=(int(cell["seed"]),), profile=cell["profile"],
                                  freeze=bool(cell["freeze"]), device=device, run_dir=run_dir, store=store,
                                  progress=False))
    per = dict(res.per_seed[0])
    per.pop("curve", None)
    return {"run_key": res.run_keys[0], "reused": bool(res.reused[0]), "metrics": per}


def _rl_entry_point() -> tuple[Callable[..., Any], type]:
    try:
        from aco_bench.rl.run import RLRunRequest, run_rl
    except ImportError as exc:
        raise ConfigError(f"--task rl needs the PPO entry point aco_bench.rl.run.run_rl, which is not available "
                          f"here ({exc})") from None
    return run_rl, RLRunRequest


def _cell_job(cell: dict[str, Any], device: str, run_dir: str, store: str, record: str | None,
              threads: int) -> dict[str, Any]:
    """Process-pool / Ray entry: errors come back as text (the sweep goes on with the other cells)."""
    os.environ.setdefault("OMP_NUM_THREADS", str(threads))
    t0 = time.perf_counter()
    try:
        out = run_cell(cell, device, run_dir, store, record, threads)
        return {**out, "ok": True, "wall_s": time.perf_counter() - t0}
    except BaseException as exc:  # reported per cell and counted as failed, never hidden
        if isinstance(exc, KeyboardInterrupt):
            raise
        return {"ok": False, "error": f"{type(exc).__name__}: {exc}\n{traceback.format_exc(limit=4)}",
                "wall_s": time.perf_counter() - t0}


# ---------------------------------------------------------------------------- the driver
def _validate(req: SweepRequest) -> None:
    if req.backend not in BACKENDS:
        raise ConfigError(f"unknown --backend {req.backend!r}; available: {', '.join(BACKENDS)}")
    if req.workers < 1:
        raise ConfigError(f"--workers must be at least 1, got {req.workers}")
    if req.address is not None and req.backend != "ray":
        raise ConfigError("--address is an option of --backend ray")
    if req.record is not None:
        from aco_bench.replay.record import RECORD_POLICIES

        if req.record not in RECORD_POLICIES:
            raise ConfigError(f"--record {req.record!r}: expected one of {', '.join(RECORD_POLICIES)}")
    if req.cells and any(c.task == "rl" for c in req.cells):
        _rl_entry_point()
    if req.backend == "ray" and req.address is not None:
        check_ray_address(req.address)  # fail in seconds, before anything is planned or built


def run_sweep(req: SweepRequest, echo: Callable[[str], None] = print) -> SweepResult:
    """Run every cell of ``req`` not already finished in the store; see the module docstring."""
    _validate(req)
    run_dir = run_root(req.run_dir)
    store_path = Path(req.store or default_store_path(run_dir))
    store = ResultsStore(store_path)
    outcomes: dict[Cell, CellOutcome] = {}
    todo: list[Cell] = []
    for cell in req.cells:
        done = finished_run(store, cell)
        if done is not None:
            eps = store.episodes(done["run_key"])
            n = max(len(eps), 1)
            metrics = {"success_rate": sum(e["success"] for e in eps) / n,
                       "route_completion": sum(e["route_completion"] for e in eps) / n, "episodes": len(eps)}
            outcomes[cell] = CellOutcome(cell, "skipped", done["run_key"], metrics)
            echo(f"skip  {cell.label()}: finished in the store ({done['run_key']})")
        else:
            todo.append(cell)
    echo(f"sweep: {len(req.cells)} cells, {len(req.cells) - len(todo)} finished already, {len(todo)} to run "
         f"({req.backend})")
    prepare_s = 0.0
    if todo:
        args = (req.device, str(run_dir), str(store_path), req.record, req.threads_per_cell)
        if req.backend == "ray":
            prepare_s = _run_ray(req, todo, args, outcomes, echo)
        else:
            prepare_s = prepare_artefacts([c.as_dict() for c in todo], req.device, str(run_dir))
            echo(f"shared artefacts ready in {prepare_s:.1f} s")
            _run_local(req, todo, args, outcomes, echo)
    return SweepResult(tuple(outcomes[c] for c in req.cells if c in outcomes), prepare_s)


def _record_outcome(cell: Cell, out: dict[str, Any], outcomes: dict[Cell, CellOutcome],
                    echo: Callable[[str], None]) -> None:
    if out.get("ok"):
        m = out["metrics"]
        outcomes[cell] = CellOutcome(cell, "done", out["run_key"], m, None, out["wall_s"])
        echo(f"done  {cell.label()}: success {100 * m['success_rate']:.1f} %, route completion "
             f"{100 * m['route_completion']:.1f} % over {m['episodes']} episodes ({out['wall_s']:.0f} s"
             f"{', reused' if out.get('reused') else ''})")
    else:
        outcomes[cell] = CellOutcome(cell, "failed", None, {}, out["error"], out.get("wall_s", 0.0))
        echo(f"FAIL  {cell.label()}: {out['error'].splitlines()[0]}")


def _run_local(req: SweepRequest, todo: list[Cell], args: tuple, outcomes: dict[Cell, CellOutcome],
               echo: Callable[[str], None]) -> None:
    if req.workers == 1:
        for cell in todo:
            _record_outcome(cell, _cell_job(cell.as_dict(), *args), outcomes, echo)
        return
    import multiprocessing as mp

    with ProcessPoolExecutor(max_workers=min(req.workers, len(todo)), mp_context=mp.get_context("spawn"),
                             max_tasks_per_child=1) as pool:
        futures = {pool.submit(_cell_job, cell.as_dict(), *args): cell for cell in todo}
        pending = set(futures)
        while pending:
            finished, pending = wait(pending, return_when=FIRST_COMPLETED)
            for fut in finished:
                try:
                    out = fut.result()
                except Exception as exc:  # the worker process died (killed, out of memory)
                    out = {"ok": False, "error": f"worker process died: {type(exc).__name__}: {exc}"}
                _record_outcome(futures[fut], out, outcomes, echo)


# ---------------------------------------------------------------------------- Ray
def check_ray_address(address: str, timeout_s: float = 3.0) -> None:
    """Fail within ``timeout_s`` with a clear error if nothing listens at a ``host:port`` /
    ``ray://host:port`` address (``auto`` and ``local`` are left to Ray)."""
    if address in ("auto", "local"):
        return
    parsed = urlparse(address if "://" in address else f"ray-gcs://{address}")
    host, port = parsed.hostname, parsed.port
    if not host or not port:
        raise ConfigError(f"--address {address!r}: expected host:port, ray://host:port or auto")
    try:
        with socket.create_connection((host, port), timeout=timeout_s):
            pass
    except OSError as exc:
        raise ConfigError(f"--address {address}: no Ray cluster answers at {host}:{port} within {timeout_s:g} s "
                          f"({exc.strerror or exc}); start one with `ray start --head` or fix the address") from None


def _run_ray(req: SweepRequest, todo: list[Cell], args: tuple, outcomes: dict[Cell, CellOutcome],
             echo: Callable[[str], None]) -> float:
    try:
        import ray
    except ImportError as exc:
        raise AcoBenchError(f"--backend ray needs the ray package ({exc})") from None
    started_here = False
    if not ray.is_initialized():
        env = {"OMP_NUM_THREADS": str(req.threads_per_cell)}
        if req.record is not None:
            env["ACO_BENCH_RECORD"] = req.record
        try:
            local = req.address is None and not os.environ.get("RAY_ADDRESS")
            ray.init(address=req.address, num_cpus=req.workers if local else None,
                     runtime_env={"env_vars": env}, log_to_driver=False,
                     include_dashboard=False, logging_level="WARNING")
        except (ConnectionError, RuntimeError, TimeoutError) as exc:
            raise ConfigError(f"cannot connect to the Ray cluster at {req.address or '(local)'}: {exc}") from None
        started_here = True
    try:
        opts = {"num_cpus": req.cpus_per_task, "num_gpus": req.gpus_per_task, "max_retries": 0}
        prepare = ray.remote(prepare_artefacts).options(**opts)
        t0 = time.perf_counter()
        ray.get(prepare.remote([c.as_dict() for c in todo], req.device, args[1]))
        prepare_s = time.perf_counter() - t0
        echo(f"shared artefacts ready in {prepare_s:.1f} s (one Ray task)")
        job = ray.remote(_cell_job).options(**opts)
        refs = {job.remote(cell.as_dict(), *args): cell for cell in todo}
        pending = list(refs)
        while pending:
            ready, pending = ray.wait(pending, num_returns=1)
            for ref in ready:
                try:
                    out = ray.get(ref)
                except Exception as exc:  # the worker died (node lost, killed)
                    out = {"ok": False, "error": f"Ray task failed: {type(exc).__name__}: {exc}"}
                _record_outcome(refs[ref], out, outcomes, echo)
        return prepare_s
    finally:
        if started_here:
            ray.shutdown()
