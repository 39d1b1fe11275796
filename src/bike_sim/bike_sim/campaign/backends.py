"""Execution backends: run cases, hand each result row to a callback as it arrives.

* :class:`LocalPool`: a process pool of ``workers`` processes on this machine. A worker that
  dies (killed, out of memory) breaks the pool; the pool is then restarted and every case
  without a result is submitted again (up to ``max_restarts`` times).
* :class:`DaskBackend`: a Dask distributed cluster, ``tcp://HOST:PORT`` (a scheduler started
  with ``dask scheduler`` and workers with ``dask worker``) or ``local:N`` (a LocalCluster of N
  single-threaded worker processes on 127.0.0.1). The scheduler re-runs the tasks of a lost
  worker on the others; each case is one task keyed by its case id.

The caller (:func:`bike_sim.campaign.store`) keeps the first result of a case id and ignores
any other, so a re-run case is never counted twice.
"""

from __future__ import annotations

import logging
import os
from collections.abc import Callable

from .runner import run_case, warm_up

__all__ = ["LocalPool", "DaskBackend", "make_backend", "BackendError"]


class BackendError(RuntimeError):
    """The backend cannot run the cases (cluster unreachable, too many lost workers)."""


_LIMITS = None


def _single_threaded_worker() -> None:
    """Initializer of the pool's workers when there are several: one BLAS/OpenMP thread each
    (as Dask's workers have). Forked workers inherit the parent's multi-threaded BLAS, whose
    threads then compete for the cores the other workers need (measured, 200 cases on 2 cores:
    2 forked workers 15.2 s against 18.0 s for 1; single-threaded workers 9.9 s)."""
    global _LIMITS
    from threadpoolctl import threadpool_limits

    _LIMITS = threadpool_limits(limits=1)   # kept for the worker's life


class LocalPool:
    name = "process-pool"

    def __init__(self, workers: int | None = None, max_restarts: int = 3):
        self.workers = max(1, int(workers or os.cpu_count() or 1))
        self.max_restarts = max_restarts
        self.restarts = 0

    def describe(self) -> str:
        return f"local process pool, {self.workers} worker(s)"

    def __enter__(self):
        warm_up()  # imported once here, shared by the forked workers
        return self

    def __exit__(self, *exc):
        pass

    def run(self, cases: list[dict], on_result: Callable[[dict], None]) -> None:
        import multiprocessing as mp
        from concurrent.futures import ProcessPoolExecutor, as_completed
        from concurrent.futures.process import BrokenProcessPool

        ctx = mp.get_context("fork") if "fork" in mp.get_all_start_methods() else None
        todo = {c["case_id"]: c for c in cases}
        while todo:
            pool = ProcessPoolExecutor(
                max_workers=self.workers, mp_context=ctx,
                initializer=_single_threaded_worker if self.workers > 1 else None)
            try:
                futs = {pool.submit(run_case, c): cid for cid, c in todo.items()}
                broken = False
                for f in as_completed(futs):
                    try:
                        row = f.result()
                    except BrokenProcessPool:
                        broken = True
                        continue
                    todo.pop(futs[f], None)
                    on_result(row)
            finally:
                # on an interrupt only the running cases are waited for, not the queue
                pool.shutdown(wait=True, cancel_futures=True)
            if broken and todo:
                self.restarts += 1
                if self.restarts > self.max_restarts:
                    raise BackendError(f"the worker pool broke {self.restarts} times; "
                                       f"{len(todo)} case(s) not run (--resume goes on)")


class DaskBackend:
    name = "dask"

    def __init__(self, address: str):
        self.address = address
        self.restarts = 0
        self._cluster = None
        self.client = None

    def describe(self) -> str:
        return f"Dask cluster {self.address}"

    def __enter__(self):
        try:
            from distributed import Client, LocalCluster
        except ImportError as exc:  # pragma: no cover - pinned in requirements
            raise BackendError(f"--cluster needs dask distributed ({exc})") from None
        try:
            if self.address.startswith("local:"):
                n = int(self.address.split(":", 1)[1])
                self._cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True,
                                             host="127.0.0.1", scheduler_port=0,
                                             dashboard_address=None,
                                             worker_dashboard_address=None,
                                             # workers outliving the scheduler at close log
                                             # heartbeat errors; failures reach the client
                                             silence_logs=logging.CRITICAL)
                self.client = Client(self._cluster)
            else:
                self.client = Client(self.address, timeout=10)
            self.client.run(warm_up)
        except (OSError, TimeoutError) as exc:
            self.close()
            raise BackendError(f"cannot connect to {self.address}: "
                               f"{' '.join(str(exc).split())}") from None
        return self

    def __exit__(self, *exc):
        self.close()

    def close(self):
        if self.client is not None:
            self.client.close()
            self.client = None
        if self._cluster is not None:
            self._cluster.close()
            self._cluster = None

    def worker_pids(self) -> list[int]:
        """Process ids of the cluster's workers (for tests and diagnostics)."""
        return sorted(self.client.run(os.getpid).values())

    def run(self, cases: list[dict], on_result: Callable[[dict], None]) -> None:
        from distributed import as_completed

        if not cases:
            return
        futs = self.client.map(run_case, cases, key=[f"case-{c['case_id']}" for c in cases],
                               retries=0)
        try:
            for f in as_completed(futs):
                try:
                    on_result(f.result())
                except Exception as exc:  # noqa: BLE001 - KilledWorker, lost cluster
                    raise BackendError(f"case {f.key}: {type(exc).__name__}: "
                                       f"{' '.join(str(exc).split())} "
                                       "(--resume goes on)") from None
        finally:
            for f in futs:
                f.release()


def make_backend(local_workers: int | None = None, cluster: str | None = None):
    """The backend of the command line options (a context manager for Dask)."""
    if cluster:
        if not (cluster.startswith("tcp://") or cluster.startswith("local:")
                and cluster[6:].isdigit() and int(cluster[6:]) >= 1):
            raise ValueError(f"--cluster: expected tcp://HOST:PORT or local:N, got {cluster!r}")
        return DaskBackend(cluster)
    if local_workers is not None and local_workers < 1:
        raise ValueError(f"--local-workers must be >= 1, got {local_workers}")
    return LocalPool(local_workers)
