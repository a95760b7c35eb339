"""Run order as a covariate: injected practice slopes are found, absent ones are not."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
import statsmodels.formula.api as smf

from nirsflow.stats import ORDER_COLUMNS, order_tests
from nirsflow.stats._design import MODALITIES

DELAYS = (0.0, 0.2, 0.5, 1.0)


def _study(slope: float, seed: int = 0, n: int = 16):
    rng = np.random.default_rng(seed)
    rows, runs = [], []
    conds = [(m, d) for m in MODALITIES for d in DELAYS]
    for p in range(n):
        order = rng.permutation(len(conds)) + 1
        person = rng.normal(0.0, 1.0)
        for (m, d), run in zip(conds, order):
            v = person + 2.0 * d + slope * run + rng.normal(0.0, 1.0)
            rows.append({"participant": f"sub-{p:02d}", "modality": m, "delay": d,
                         "measure": "completion_time_s", "roi": "", "value": v})
            runs.append({"participant": f"sub-{p:02d}", "modality": m, "delay": d, "run": run})
    return pd.DataFrame(rows), pd.DataFrame(runs)


def test_injected_run_slope_recovered_and_matches_within_subject_ols():
    measures, runs = _study(slope=-0.3)
    out = order_tests(measures, runs)
    assert list(out.columns) == list(ORDER_COLUMNS)
    assert list(out.term) == ["modality", "delay", "modality*delay", "run"]
    run = out[out.term == "run"].iloc[0]
    assert run.p < 1e-6
    # independent reference: OLS with participant fixed effects (balanced design, the
    # within-subject slope is what both estimate)
    df = measures.merge(runs)
    ols = smf.ols("value ~ C(modality) * C(delay) + run + C(participant)", df).fit()
    assert run.coef == pytest.approx(ols.params["run"], abs=0.01)
    assert run.coef == pytest.approx(-0.3, abs=0.08)
    assert out[out.term == "delay"].iloc[0].p < 1e-6


def test_no_order_effect_no_run_term():
    measures, runs = _study(slope=0.0, seed=1)
    run = order_tests(measures, runs).query("term == 'run'").iloc[0]
    assert run.p > 0.01
    assert abs(run.coef) < 0.08


def test_too_few_participants_gives_nan_rows():
    measures, runs = _study(slope=0.1, n=2)
    out = order_tests(measures, runs)
    assert out.statistic.isna().all() and (out.n == 2).all()
