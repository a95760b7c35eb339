"""One way to run per-participant work in parallel: a ``concurrent.futures.Executor``.

``analyse-study`` (and ``run-study``, through ``sim``) map a function over
participants with :func:`map_ordered` on the executor :func:`executor_for`
gives: none (serial, in this process), a ``ProcessPoolExecutor`` whose workers
each get ``max(1, cores // workers)`` BLAS threads, or a Dask cluster's
executor (``distributed.Client(address).get_executor()``), whose tasks run with
one BLAS thread each (a Dask worker runs several tasks in threads). The
results come back in input order whatever order the tasks finish in.
"""

from __future__ import annotations

import concurrent.futures as cf
import os
import threading
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager

from tqdm.auto import tqdm

from .errors import UserError

__all__ = ["executor_for", "map_ordered"]

_BLAS_LIMIT = None  # the worker's limiter, kept (it holds the limits it replaced)
_THREAD_CAP = threading.local()  # the limiter _Capped keeps in each worker thread
_CAP_LOCK = threading.Lock()  # one task thread at a time sets and checks the cap


def _blas_above(n_threads: int) -> bool:
    """Whether a loaded BLAS would use more than ``n_threads`` threads now."""
    from threadpoolctl import threadpool_info

    return any(i["num_threads"] > n_threads for i in threadpool_info() if i["user_api"] == "blas")


def cap_blas(n_threads: int):
    """At most ``n_threads`` BLAS/OpenMP threads in this process, checked; the limiter.

    Since threadpoolctl 3.8 only one Python thread at a time (the
    "controlling thread", the first to set a limit outside a ``with`` block
    and until it clears it) may change OpenBLAS's process-wide thread count,
    and a call from any other thread is silently ignored. A cap set from a
    task thread of a Dask worker can therefore be a no-op: another task
    thread took control and has not set its limit yet (the race that failed
    CI once), or a thread that is still alive left control behind. So the cap
    is set under a lock, read back, and where it did not take, control is
    taken over (``OpenBLASController.clear_controlling_thread(force=True)``)
    and it is set again. The cap is meant for the whole worker process.
    """
    from threadpoolctl import threadpool_limits

    with _CAP_LOCK:
        limiter = threadpool_limits(limits=n_threads)
        if _blas_above(n_threads) and release_openblas_control():
            limiter = threadpool_limits(limits=n_threads)
        return limiter


def release_openblas_control() -> bool:
    """Let any Python thread set OpenBLAS's limit again (threadpoolctl >= 3.8); False before 3.8."""
    import threadpoolctl

    clear = getattr(getattr(threadpoolctl, "OpenBLASController", None),
                    "clear_controlling_thread", None)  # fmt: skip
    if clear is None:
        return False
    clear(force=True)
    return True


def limit_blas(n_threads: int) -> None:
    """Process-pool initialiser: at most ``n_threads`` BLAS/OpenMP threads in this worker.

    ``workers`` processes each running BLAS on every core oversubscribe the
    machine; on 2 cores with 2 workers the AR-IRLS GLM runs ~1.8x faster with
    one thread per worker. The worker also exits with its parent.
    """
    global _BLAS_LIMIT
    from .io.workers import die_with_parent

    die_with_parent()  # a killed command leaves no worker behind
    _BLAS_LIMIT = cap_blas(n_threads)


class _Capped:
    """``fn(x)`` under a BLAS thread cap (for executors without an initialiser: Dask).

    The cap is set at the start of every task and kept, not entered and left
    around each task: depending on how the BLAS was built its thread setting
    is process-wide (pthreads) or per calling thread (OpenMP builds), and a
    task restoring the limit on its way out could lift it under a task still
    running beside it. It is set again at each task (a few ms, against tasks
    of seconds) rather than once per thread, because other code in the
    worker's process — an in-process cluster, a library's own
    ``threadpool_limits`` block — may restore the process-wide limit
    between two tasks. Keeping the cap is what :func:`limit_blas` does for a
    process pool.
    """

    def __init__(self, fn: Callable, n_threads: int) -> None:
        self.fn, self.n_threads = fn, n_threads

    def __call__(self, x):
        _THREAD_CAP.limit = cap_blas(self.n_threads)
        return self.fn(x)


@contextmanager
def executor_for(n_items: int, *, workers: int = 1, dask_address: str | None = None,
                 connect_timeout_s: float = 10.0) -> Iterator[cf.Executor | None]:
    """The executor for ``n_items`` tasks: None (serial), a process pool, or Dask's.

    Raises
    ------
    UserError
        ``workers < 1``, or a Dask scheduler that cannot be reached.
    """
    if workers < 1:
        raise UserError(f"--workers must be >= 1, got {workers}")
    if dask_address is not None:
        from distributed import Client

        try:
            client = Client(dask_address, timeout=f"{connect_timeout_s}s")
        except (OSError, TimeoutError) as err:
            raise UserError(f"cannot reach the Dask scheduler at {dask_address} ({err})",
                            hint="start one (dask scheduler) or drop --dask") from None
        try:
            ex = client.get_executor()
            ex._nirsflow_blas = 1  # one BLAS thread per task
            yield ex
        finally:
            client.close()
        return
    if workers <= 1 or n_items <= 1:
        yield None
        return
    n = min(workers, n_items)
    blas = max(1, (os.cpu_count() or 1) // n)
    with cf.ProcessPoolExecutor(max_workers=n, initializer=limit_blas, initargs=(blas,)) as pool:
        yield pool


def map_ordered(fn: Callable, items: Sequence, executor: cf.Executor | None, *, desc: str,
                progress: bool = False, unit: str = "participant") -> list:
    """``[fn(x) for x in items]`` on ``executor`` (serial if None), in input order."""
    bar = tqdm(total=len(items), desc=desc, unit=unit, disable=not progress)
    try:
        if executor is None:
            out = []
            for x in items:
                out.append(fn(x))
                bar.update()
            return out
        blas = getattr(executor, "_nirsflow_blas", None)
        task = fn if blas is None else _Capped(fn, blas)
        futures = {executor.submit(task, x): i for i, x in enumerate(items)}
        results: dict[int, object] = {}
        for fut in cf.as_completed(futures):
            results[futures[fut]] = fut.result()
            bar.update()
        return [results[i] for i in range(len(items))]
    finally:
        bar.close()
