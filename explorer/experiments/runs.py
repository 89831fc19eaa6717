"""The runs of a campaign (`ugw benchmark`, `ugw stress`) and where they execute.

A `Job` is one exploration: a strategy and a seed on the campaign's configuration, with an
optional run function (default `explorer.sim.run.run_exploration`) and tags that tell
apart jobs of the same strategy and seed (the stress scenario and strength). `execute` runs
jobs in-process, in a local spawn process pool or on a Dask cluster, hands every finished
run to a callback as it arrives (the campaign persists it at once) and returns the records
in job order, so the executor never changes the result.

Ctrl-C: spawned workers share the terminal's process group, so they receive SIGINT too.
They ignore it (SIGINT is blocked while they are spawned and set to SIG_IGN before it is
unblocked in them); the main process gets the KeyboardInterrupt, terminates the workers and
re-raises it, and no worker prints a traceback. A bad --scheduler address is refused by
`check_scheduler` before any `Client` is built.
"""

from __future__ import annotations

import asyncio
import contextlib
import multiprocessing
import os
import signal
import socket
import threading
import time
from collections.abc import Callable, Iterator, Mapping, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass, field
from typing import Any

from ugw_slam.core.config import Config
from ugw_slam.core.errors import ConfigError

RunFn = Callable[[Config], Any]
#: how long the scheduler check and the Dask client may take to connect [s]
CONNECT_TIMEOUT_S = 10.0


@dataclass(frozen=True)
class RunRecord:
    """What a campaign keeps of one exploration: its trace and how it ended."""

    strategy: str
    seed: int
    distance_m: list[float]
    coverage: list[float]
    error_coverage: list[float]
    min_edge_distance_m: float
    stopped_because: str
    steps: int
    #: how long the run took on its worker; not part of the result (executors differ)
    wall_time_s: float = field(default=0.0, compare=False)

    @classmethod
    def from_result(cls, strategy: str, seed: int, result: Any,
                    wall_time_s: float = 0.0) -> RunRecord:
        """From an `ExplorationResult` (or anything with its trace attributes)."""
        return cls(strategy=strategy, seed=seed, wall_time_s=wall_time_s,
                   distance_m=[float(v) for v in result.distance_m],
                   coverage=[float(v) for v in result.coverage],
                   error_coverage=[float(v) for v in result.error_coverage],
                   min_edge_distance_m=float(result.min_edge_distance_m),
                   stopped_because=str(result.stopped_because), steps=int(result.steps))

    @property
    def trace(self) -> tuple[list[float], list[float]]:
        return self.distance_m, self.coverage

    @property
    def final_coverage(self) -> float:
        return self.coverage[-1] if self.coverage else 0.0

    def to_json(self) -> dict[str, Any]:
        """One line of runs.jsonl (a NaN distance is written as null by the caller)."""
        return {"strategy": self.strategy, "seed": self.seed,
                "trace": {"distance_m": self.distance_m, "coverage": self.coverage,
                          "error_coverage": self.error_coverage},
                "distance_m": self.distance_m[-1] if self.distance_m else 0.0,
                "coverage": self.final_coverage,
                "min_edge_distance_m": self.min_edge_distance_m,
                "stopped_because": self.stopped_because, "steps": self.steps,
                "wall_time_s": round(self.wall_time_s, 3)}

    @classmethod
    def from_json(cls, data: Mapping[str, Any]) -> RunRecord:
        """The record `to_json` wrote (KeyError/TypeError/ValueError if it is not one)."""
        trace = data["trace"]
        edge = data["min_edge_distance_m"]
        return cls(strategy=str(data["strategy"]), seed=int(data["seed"]),
                   distance_m=[float(v) for v in trace["distance_m"]],
                   coverage=[float(v) for v in trace["coverage"]],
                   error_coverage=[float(v) for v in trace["error_coverage"]],
                   min_edge_distance_m=float("nan") if edge is None else float(edge),
                   stopped_because=str(data["stopped_because"]), steps=int(data["steps"]),
                   wall_time_s=float(data.get("wall_time_s", 0.0)))


def run_one(config: Config, strategy: str, seed: int, run_fn: RunFn | None = None) -> RunRecord:
    """One job: the run of `strategy` with `seed` (picklable, executed on a worker)."""
    if run_fn is None:
        from explorer.sim.run import run_exploration
        run_fn = run_exploration
    cfg = config.replace(seed=seed, **{"explorer.strategy": strategy})
    t0 = time.perf_counter()
    result = run_fn(cfg)
    return RunRecord.from_result(strategy, seed, result, time.perf_counter() - t0)


@dataclass(frozen=True)
class Job:
    """One exploration of a campaign; `key` identifies it in runs.jsonl."""

    strategy: str
    seed: int
    run_fn: RunFn | None = None
    #: (name, value) pairs written beside the record, e.g. the stress scenario and strength
    tags: tuple[tuple[str, Any], ...] = ()

    @property
    def key(self) -> tuple[Any, ...]:
        return (*(v for _, v in self.tags), self.strategy, self.seed)


def executor_name(workers: int | None, scheduler: str | None, n_jobs: int) -> str:
    """'dask:ADDRESS', 'in-process' or 'process-pool:K' for these execution flags."""
    if scheduler is not None:
        return f"dask:{scheduler}"
    n = workers or os.cpu_count() or 1
    return "in-process" if n == 1 else f"process-pool:{max(1, min(n, n_jobs))}"


def execute(config: Config, jobs: Sequence[Job], *, done: Mapping[tuple, RunRecord] | None = None,
            on_record: Callable[[Job, RunRecord], None] | None = None,
            workers: int | None = None, scheduler: str | None = None, progress: bool = True,
            desc: str = "runs") -> list[RunRecord]:
    """Run the jobs whose key is not in `done` and return every record in job order.

    on_record(job, record) is called in this process as each run finishes. The progress bar
    counts runs (with an ETA) and starts at the number already done. A KeyboardInterrupt
    stops the executor (pool workers are terminated) and is re-raised.
    """
    from tqdm import tqdm

    records = dict(done or {})
    todo = [job for job in jobs if job.key not in records]

    def finish(job: Job, record: RunRecord) -> None:
        records[job.key] = record
        if on_record is not None:
            on_record(job, record)
        bar.update()

    bar = tqdm(total=len(jobs), initial=len(jobs) - len(todo), desc=desc, unit="run",
               disable=not progress)
    try:
        if scheduler is not None and todo:
            _run_dask(config, todo, scheduler, finish)
        elif executor_name(workers, None, len(todo)) == "in-process":
            for job in todo:
                finish(job, run_one(config, job.strategy, job.seed, job.run_fn))
        elif todo:
            _run_pool(config, todo, min(workers or os.cpu_count() or 1, len(todo)), finish)
    finally:
        bar.close()
    return [records[job.key] for job in jobs if job.key in records]


#: worker processes get one BLAS/OpenMP thread each (the pool already fills the cores)
_SINGLE_THREAD_ENV = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")


def _worker_init() -> None:
    """Pool worker initializer: Ctrl-C is the main process's to handle (module docstring).

    The worker's progress bars get a thread lock instead of tqdm's default multiprocessing
    semaphore, which a terminated worker would leave behind ("leaked semaphore" warning).
    """
    from tqdm import tqdm

    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGINT})
    tqdm.set_lock(threading.RLock())


@contextlib.contextmanager
def _sigint_blocked() -> Iterator[None]:
    """Block SIGINT in this thread; processes started meanwhile inherit the blocked mask,
    and a Ctrl-C that arrives meanwhile is delivered when the block ends."""
    signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGINT})


def _run_pool(config: Config, jobs: Sequence[Job], n: int,
              finish: Callable[[Job, RunRecord], None]) -> None:
    saved = {k: os.environ.get(k) for k in _SINGLE_THREAD_ENV}
    for k in _SINGLE_THREAD_ENV:
        os.environ.setdefault(k, "1")  # inherited by the spawned workers
    pool = ProcessPoolExecutor(max_workers=n, mp_context=multiprocessing.get_context("spawn"),
                               initializer=_worker_init)
    try:
        with _sigint_blocked():  # the workers are spawned by the submissions
            futures = {pool.submit(run_one, config, job.strategy, job.seed, job.run_fn): job
                       for job in jobs}
        for fut in as_completed(futures):
            finish(futures[fut], fut.result())
    except BaseException:
        # a failed job or Ctrl-C stops the rest at once; the workers ignore SIGINT
        for process in list(getattr(pool, "_processes", {}).values()):
            process.terminate()
        raise
    finally:
        pool.shutdown(wait=True, cancel_futures=True)
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


def check_scheduler(address: str, timeout_s: float = CONNECT_TIMEOUT_S) -> None:
    """ConfigError naming `address` unless a Dask scheduler answers there within timeout_s.

    The form is checked first (a known protocol; host and port for the network ones), then
    a TCP connection and the scheduler's identity, so no `Client` is ever built on a bad
    address (its failed construction prints a traceback from `Client.__del__` at exit).
    """
    try:
        from distributed.comm.addressing import parse_address, parse_host_port
        from distributed.comm.registry import backends
    except ImportError:
        raise ConfigError("--scheduler needs dask.distributed: pip install "
                          "'ugw-slam[distributed]'") from None
    bad = f"--scheduler {address!r}"
    scheme, location = parse_address(address)
    if scheme not in backends:
        raise ConfigError(f"{bad}: unknown protocol {scheme!r} (known: "
                          f"{', '.join(sorted(backends))})")
    if scheme != "inproc":
        try:
            host, port = parse_host_port(location)
            if not host or not 0 < int(port) < 65536:
                raise ValueError
        except ValueError:
            raise ConfigError(f"{bad}: not an address PROTOCOL://HOST:PORT "
                              "(e.g. tcp://10.0.0.5:8786)") from None
        try:
            socket.create_connection((host, int(port)), timeout=timeout_s).close()
        except OSError as exc:
            raise ConfigError(f"{bad}: cannot connect ({exc.strerror or exc})") from None
    try:
        info = asyncio.run(_identity(address, timeout_s))
    except Exception:  # whatever fails (closed, timed out, not Dask's protocol): no scheduler
        info = None
    if not isinstance(info, dict) or info.get("type") != "Scheduler":
        raise ConfigError(f"{bad}: no Dask scheduler answers there within {timeout_s:g} s")


async def _identity(address: str, timeout_s: float) -> Any:
    """The reply of the server at `address` to Dask's identity request."""
    from distributed.comm import connect

    comm = await asyncio.wait_for(connect(address, timeout=timeout_s), timeout_s)
    try:
        await asyncio.wait_for(comm.write({"op": "identity"}), timeout_s)
        return await asyncio.wait_for(comm.read(), timeout_s)
    finally:
        comm.abort()


def _run_dask(config: Config, jobs: Sequence[Job], scheduler: str,
              finish: Callable[[Job, RunRecord], None]) -> None:
    """On the cluster at `scheduler` (checked by `check_scheduler` beforehand)."""
    from dask.distributed import Client
    from dask.distributed import as_completed as dask_completed

    try:
        client = Client(scheduler, timeout=f"{CONNECT_TIMEOUT_S:g}s", set_as_default=False)
    except (OSError, TimeoutError) as exc:
        raise ConfigError(f"--scheduler {scheduler!r}: cannot connect ({exc})") from None
    with client:
        futures = [client.submit(run_one, config, job.strategy, job.seed, job.run_fn,
                                 pure=False) for job in jobs]
        index = {f.key: job for f, job in zip(futures, jobs, strict=True)}
        for fut in dask_completed(futures, loop=client.loop):
            finish(index[fut.key], fut.result())
