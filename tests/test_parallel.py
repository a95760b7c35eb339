"""nirsflow.parallel: one executor code path for analyse-study (serial, processes, Dask)."""

from __future__ import annotations

import os

import pytest

from cli.analyse_study import build_parser
from nirsflow.errors import UserError
from nirsflow.parallel import executor_for, map_ordered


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
