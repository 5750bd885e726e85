"""Where jobs run: in this process, on a local process pool, or on a Dask cluster; the
results are the same bytes whichever."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING, Any

from grasp_bench.logs import progress

if TYPE_CHECKING:
    pass


class _Pinned:
    """A job that first checks numpy runs its machine-independent loops where it runs (in
    this process, a local worker or a Dask worker on another machine), and starts from
    fresh physics worlds: its bytes then depend on the job alone, not on the jobs its
    worker ran before (physics.reset_kept_worlds)."""

    def __init__(self, fn: Callable[[Any], Any]):
        self.fn = fn

    def __call__(self, job: Any) -> Any:
        from grasp_bench.determinism import require_pinned
        from grasp_bench.simulation.physics import reset_kept_worlds

        require_pinned()
        reset_kept_worlds()
        return self.fn(job)


class Runner:
    """Runs jobs on a local process pool (``workers``) or a Dask cluster (``scheduler``).
    ``spawn`` starts the local workers as fresh interpreters instead of forks of this one:
    for jobs that run someone else's code, as a fork of a process that has run torch's
    OpenMP threads hangs at its first parallel loop (pytorch/pytorch#17199)."""

    def __init__(self, workers: int = 1, scheduler: str | None = None,
                 client: Any = None, spawn: bool = False):
        from grasp_bench.determinism import require_pinned

        require_pinned()  # the parent assembles and ranks too
        self.spawn = spawn
        self.workers = workers
        self.scheduler = scheduler
        self.client = client
        self._pool: Any = None

    def close(self) -> None:
        """Stop the local worker processes (started once, on first use, for every stage)."""
        if self._pool is not None:
            self._pool.shutdown()
            self._pool = None

    def map(self, fn: Callable[[Any], Any], jobs: Sequence[Any], desc: str) -> list[Any]:
        if not jobs:
            return []
        fn = _Pinned(fn)
        if self.client is not None or self.scheduler is not None:
            return self._dask(fn, jobs, desc)
        if self.workers <= 1:
            return [fn(j) for j in progress(jobs, desc=desc)]
        from concurrent.futures import ProcessPoolExecutor

        if self._pool is None:
            import multiprocessing

            context = multiprocessing.get_context("spawn") if self.spawn else None
            self._pool = ProcessPoolExecutor(self.workers, mp_context=context)
        return list(progress(self._pool.map(fn, jobs), total=len(jobs), desc=desc))

    def _dask(self, fn: Callable[[Any], Any], jobs: Sequence[Any], desc: str) -> list[Any]:
        from distributed import as_completed

        client = self.client or _connect(str(self.scheduler))
        try:
            futures = client.map(fn, list(jobs), pure=False)
            for _ in progress(as_completed(futures), total=len(futures), desc=desc):
                pass
            return list(client.gather(futures))
        finally:
            if self.client is None:
                client.close()


#: Seconds to wait for a Dask scheduler before saying it cannot be reached.
CONNECT_TIMEOUT_S = 10


def _connect(address: str) -> Any:
    """A Dask client of the scheduler at ``address``, or one line saying why there is none
    (not "cannot write", which a caller's OSError handler would say of it)."""
    from distributed import Client

    from grasp_bench.errors import GraspBenchError

    try:
        return Client(address, timeout=CONNECT_TIMEOUT_S)
    except (OSError, TimeoutError, ValueError, TypeError) as exc:
        reason = " ".join(str(exc).split())[:160] or type(exc).__name__
        raise GraspBenchError(f"cannot connect to the Dask scheduler {address!r} ({reason}); "
                              "start one (`dask scheduler`) or give its address as "
                              "tcp://HOST:PORT") from None
