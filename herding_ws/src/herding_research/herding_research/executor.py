"""Where a study's runs are run: one small interface, three backends.

Every command that runs many starts (`herd sweep`, `herd winnable --search --sweep`, the sections of
scripts/results) hands its runs to an ``Executor``:

- ``InProcess`` (``--jobs 1``): one after the other, in this process;
- ``Dask`` on a ``LocalCluster`` of ``--jobs`` worker processes, one thread each (the default, sized to
  the cores);
- ``Dask`` on an existing scheduler (``--scheduler tcp://HOST:8786``, or ``HERDING_SCHEDULER``): a lab's
  cluster, deployed by dask-jobqueue (SLURM, PBS), dask-kubernetes or by hand (``dask scheduler``,
  ``dask worker tcp://HOST:8786 --nthreads 1`` on each machine).

A run is a pure function of its job (ranges, controller, seed, mode): the same job gives the same row on
any backend. Results come back as each run finishes, so a caller writes each row once it is done. A task
whose worker dies is run again elsewhere (Dask reschedules it, up to three deaths); one that raises
becomes ``on_error``'s row. The workers run the project installed on their machine; nothing is shipped to
them but the job, and a worker whose copy of the core differs from this one's is refused by name (when
the cluster is reached, and by every task it is given if it joins later).
"""

from __future__ import annotations

import functools
import hashlib
import logging
import os
import sys
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path
from typing import Any, Protocol, TypeVar

J = TypeVar("J")
R = TypeVar("R")

SCHEDULER_ENV = "HERDING_SCHEDULER"
# A task that raised is not run again: the run functions turn their own exceptions into rows, so an
# exception that reaches Dask is deterministic (bad input) and would raise again. A task whose worker
# died is another thing: the scheduler runs it again on another worker, up to
# distributed.scheduler.allowed-failures (3) deaths, before it is a failed row (KilledWorker).
RETRIES = 0
WORKER_WAIT = 60.0  # s: how long a scheduler without workers is waited for
CONNECT_TIMEOUT = 15.0  # s: how long a scheduler that does not answer is tried
# the packages a worker runs; their sources must be the same on every worker as here
CODE_PACKAGES = ("herding_core", "herding_research")


# What a worker does besides running: the defaults cost a run 21 % of its time here (200 robust 3 v 3
# runs on 2 workers, mean 0.284 s a run against 0.238 s in a process pool). The statistical profiler
# samples the running thread every 10 ms, and the memory and system monitors and the event loop's tick
# wake 10 to 50 times a second. Off or slowed, a run costs 4 % more than in the pool (scripts/bench
# sweep). Set for a local cluster (its workers take the client's config); a lab's workers read their
# own (DASK_DISTRIBUTED__WORKER__PROFILE__ENABLED=False and so on: docs/DEVELOPING.md).
QUIET_WORKERS = {
    "distributed.worker.profile.enabled": False,
    "distributed.worker.memory.monitor-interval": "5s",
    "distributed.admin.system-monitor.interval": "5s",
    "distributed.admin.tick.interval": "1s",
}


class ExecutorError(RuntimeError):
    """A backend that cannot run this project's jobs (no scheduler there, workers of another version)."""


class Executor(Protocol):
    """Runs ``fn`` on every job; yields the results as runs finish (in any order)."""

    name: str

    def map(
        self, fn: Callable[[J], R], jobs: Sequence[J], on_error: Callable[[J, BaseException], R]
    ) -> Iterator[R]: ...

    def close(self) -> None: ...

    def __enter__(self) -> Executor: ...

    def __exit__(self, *exc: object) -> None: ...


def code_fingerprint() -> str:
    """A digest of the sources of CODE_PACKAGES as installed here: two machines with the same digest run
    the same core, so a start gives the same row on both."""
    h = hashlib.sha256()
    for name in CODE_PACKAGES:
        module = __import__(name)
        root = Path(str(module.__file__)).resolve().parent
        for path in sorted(root.rglob("*.py")):
            h.update(str(path.relative_to(root)).encode())
            h.update(path.read_bytes())
    return h.hexdigest()[:16]


@functools.cache
def _fingerprint_here() -> str:
    return code_fingerprint()


def run_checked(fn: Callable[[J], R], fingerprint: str, job: J) -> R:
    """``fn(job)`` on a worker whose sources are those of ``fingerprint``; on another, an error that
    names the worker (its row says so: a worker that joined after the cluster was checked, from
    another checkout, gives no row of its own)."""
    here = _fingerprint_here()
    if here != fingerprint:
        from distributed import get_worker

        raise ExecutorError(
            f"worker {get_worker().address} runs another version of {' and '.join(CODE_PACKAGES)} (sources "
            f"{here}, the client's {fingerprint}): it joined after the cluster was checked; start it from the same "
            "checkout"
        )
    return fn(job)


def worker_modules() -> dict[str, bool]:
    """What a worker process has imported of ROS (none is needed to run a start)."""
    return {m: m in sys.modules for m in ("rclpy", "herding_ros", "herding_control", "herding_msgs")}


class InProcess:
    """One run after the other in this process (``--jobs 1``): the reference the others must equal."""

    name = "in-process"
    dashboard: str | None = None

    def map(self, fn: Callable[[J], R], jobs: Sequence[J], on_error: Callable[[J, BaseException], R]) -> Iterator[R]:
        for job in jobs:
            try:
                yield fn(job)
            except Exception as e:  # recorded as the job's row
                yield on_error(job, e)

    def close(self) -> None:
        pass

    def __enter__(self) -> InProcess:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


class Dask:
    """Runs on a Dask cluster: a LocalCluster of ``workers`` processes started on first use, or the
    scheduler at ``address``. Each job is a task of its own (``pure``: its key is the job's hash)."""

    def __init__(self, workers: int = 0, address: str | None = None) -> None:
        if address is None and workers < 1:
            raise ValueError("a local Dask cluster needs at least one worker")
        self.workers = workers
        self.address = address
        self.name = f"Dask scheduler {address}" if address else f"local Dask cluster of {workers} workers"
        self._client: Any = None
        self._cluster: Any = None

    @property
    def dashboard(self) -> str | None:
        return None if self._client is None else self._client.dashboard_link

    def client(self) -> Any:
        """The Dask client, the cluster started (or the scheduler reached) on first use."""
        if self._client is not None:
            return self._client
        import dask
        from dask.distributed import Client, LocalCluster

        try:
            if self.address is None:
                dask.config.set(QUIET_WORKERS)
                self._cluster = LocalCluster(
                    n_workers=self.workers,
                    threads_per_worker=1,
                    processes=True,
                    host="127.0.0.1",
                    dashboard_address="127.0.0.1:0",
                    scheduler_port=0,
                    # Dask's own log lines (a run that raised, a worker restarted) would tear the progress
                    # bar; what they say comes back as rows, and as this module's messages
                    silence_logs=logging.CRITICAL,
                )
                self._client = Client(self._cluster)
            else:
                self._client = Client(self.address, timeout=f"{CONNECT_TIMEOUT:g}s")
        except (OSError, TimeoutError) as e:
            self.close()
            raise ExecutorError(f"{self.name}: cannot connect: {e}") from e
        self._check_workers()
        print(f"herd: {self.name}; dashboard: {self.dashboard}", file=sys.stderr)
        return self._client

    def _check_workers(self) -> None:
        """Every worker there now runs the sources this process runs (a worker that joins later, as an
        autoscaling deployment's do, is checked by each task it is given: ``run_checked``)."""
        if not self._client.scheduler_info(n_workers=-1).get("workers"):
            print(f"herd: {self.name}: no workers yet; waiting {WORKER_WAIT:g} s for one", file=sys.stderr)
            try:
                self._client.wait_for_workers(1, timeout=WORKER_WAIT)
            except TimeoutError as e:
                raise ExecutorError(f"{self.name}: no worker joined in {WORKER_WAIT:g} s") from e
        here = _fingerprint_here()
        try:
            theirs = self._client.run(code_fingerprint)
        except Exception as e:  # a worker that cannot import the project at all
            raise ExecutorError(
                f"{self.name}: a worker cannot run the project ({type(e).__name__}: {e}); install this "
                "project on every worker (scripts/setup) and start the workers in its environment"
            ) from e
        other = sorted(w for w, fp in theirs.items() if fp != here)
        if other:
            raise ExecutorError(
                f"{self.name}: workers {', '.join(other)} run another version of {' and '.join(CODE_PACKAGES)} "
                f"(sources {theirs[other[0]]}, here {here}): the same start would give another row there"
            )

    def map(self, fn: Callable[[J], R], jobs: Sequence[J], on_error: Callable[[J, BaseException], R]) -> Iterator[R]:
        if not jobs:
            return
        from dask.distributed import as_completed

        client = self.client()
        from dask.base import tokenize

        fingerprint = _fingerprint_here()
        checked = functools.partial(run_checked, fn, fingerprint)
        name = getattr(fn, "__name__", "run")  # the dashboard's name for the tasks: the run's, not the check's
        keys = [f"{name}-{tokenize(name, fingerprint, job)}" for job in jobs]
        futures = client.map(checked, list(jobs), key=keys, retries=RETRIES)
        job_of = {f.key: job for f, job in zip(futures, jobs, strict=True)}
        try:
            for future in as_completed(futures):
                if future.status == "finished":
                    yield future.result()
                else:  # it raised, or the workers that ran it kept dying (KilledWorker)
                    yield on_error(job_of[future.key], future.exception())
                future.release()
        finally:  # interrupted (or the caller stopped reading): the runs not done are not left running
            client.cancel([f for f in futures if not f.done()])

    def close(self) -> None:
        for thing in (self._client, self._cluster):
            if thing is not None:
                try:
                    thing.close()
                except Exception:  # closing a cluster whose workers were killed
                    pass
        self._client = self._cluster = None

    def __enter__(self) -> Dask:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def open_executor(jobs: int, scheduler: str | None = None) -> Executor:
    """The backend of ``--jobs`` and ``--scheduler``: a scheduler given (or HERDING_SCHEDULER set) is
    used whatever ``jobs`` says; otherwise ``jobs`` 1 runs in-process and more on a local cluster of
    that many workers."""
    address = scheduler or os.environ.get(SCHEDULER_ENV) or None
    if address:
        return Dask(address=address)
    if jobs < 1:
        raise ValueError(f"--jobs {jobs}: at least 1")
    return InProcess() if jobs == 1 else Dask(workers=jobs)
