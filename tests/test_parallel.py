"""nirsflow.parallel: one executor code path for analyse-study (serial, processes, Dask)."""

from __future__ import annotations

import os
import threading

import numpy as np  # noqa: F401  (loads its OpenBLAS, which the cap tests read)
import pytest
from threadpoolctl import threadpool_info, threadpool_limits

from cli.analyse_study import build_parser
from nirsflow.errors import UserError
from nirsflow.parallel import cap_blas, executor_for, map_ordered, release_openblas_control


def _blas_threads(x):
    """(x squared, the BLAS thread limit seen inside the task)."""
    from threadpoolctl import threadpool_info

    blas = [p["num_threads"] for p in threadpool_info() if p["user_api"] == "blas"]
    return x * x, (min(blas) if blas else None)


def test_serial_and_process_pool_give_ordered_results_with_the_blas_cap():
    items = list(range(7))
    with executor_for(len(items), workers=1) as ex:
        assert ex is None
        serial = map_ordered(_blas_threads, items, ex, desc="t")
    with executor_for(len(items), workers=2) as ex:
        pooled = map_ordered(_blas_threads, items, ex, desc="t")
    assert [r[0] for r in serial] == [r[0] for r in pooled] == [x * x for x in items]
    cap = max(1, (os.cpu_count() or 1) // 2)
    assert all(r[1] is None or r[1] <= cap for r in pooled)


def test_dask_cluster_gives_the_same_ordered_results_one_blas_thread_per_task():
    distributed = pytest.importorskip("distributed")
    with distributed.LocalCluster(n_workers=1, threads_per_worker=2, processes=False,
                                  dashboard_address=None) as cluster:
        with executor_for(5, dask_address=cluster.scheduler_address) as ex:
            out = map_ordered(_blas_threads, list(range(5)), ex, desc="t")
    assert [r[0] for r in out] == [0, 1, 4, 9, 16]
    assert all(r[1] is None or r[1] == 1 for r in out)


def _openblas_threads() -> list[int]:
    return [i["num_threads"] for i in threadpool_info() if i["internal_api"] == "openblas"]


def test_the_cap_takes_while_another_live_thread_controls_openblas():
    """threadpoolctl >= 3.8 ignores a limit set from any Python thread but the one that
    last took control of OpenBLAS's process-wide pool; the cap must still take."""
    if not _openblas_threads():
        pytest.skip("no OpenBLAS loaded")
    if (os.cpu_count() or 1) < 2:
        pytest.skip("OpenBLAS caps its threads at the cores: needs two")
    original = threadpool_info()
    took, done = threading.Event(), threading.Event()

    def controller():
        threadpool_limits(limits=2)  # outside a with-block: this thread keeps control
        took.set()
        done.wait(30)

    t = threading.Thread(target=controller, daemon=True)
    t.start()
    try:
        assert took.wait(30)
        assert max(_openblas_threads()) == 2
        cap_blas(1)
        assert _openblas_threads() and max(_openblas_threads()) == 1
    finally:
        done.set()
        t.join(30)
        release_openblas_control()
        threadpool_limits(limits=original)
        release_openblas_control()


def test_bad_workers_and_unreachable_scheduler_are_user_errors():
    with pytest.raises(UserError, match="--workers must be >= 1"):
        with executor_for(3, workers=0):
            pass
    with pytest.raises(UserError, match="cannot reach the Dask scheduler"):
        with executor_for(3, dask_address="tcp://127.0.0.1:1", connect_timeout_s=1):
            pass


def test_analyse_study_cli_takes_dask():
    args = build_parser().parse_args(["S", "--out", "R", "--dask", "tcp://h:8786"])
    assert args.dask == "tcp://h:8786"
