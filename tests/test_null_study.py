"""A null study through nirsflow's own analysis has no modality effect (issue 6, point 4).

Ten simulated participants whose workload model gives every modality the
same spatial load and every trial the same event counts
(``benchmarks/_null_study.py``), in short sessions so that the test fits CI
(4 Hz, 10 s baseline, 20 s trials, 20 s rests: 10 min per session instead of
49), each written as SNIRF + events.tsv into a study folder and analysed as
``analyse-study`` does: ``analyse_participant`` with the default
``AnalysisConfig`` (SCI, wavelet, FIR, MBLL, AR-IRLS GLM with short channels,
SCI-weighted ROI betas), then ``assemble_measures`` and ``run_tests``.

Why the check is exact. Each participant's 12 conditions come in a seeded
random order, and the generator treats the modality labels alike, so within a
participant the labels are exchangeable under the null: whatever the noise,
the GLM and the ROI averaging do (they too treat conditions alike), each
(measure, ROI, delay) cell's Friedman statistic Q has exactly the permutation
distribution of :func:`friedman_null_sf` (10 blocks, 3 treatments). The test
fails if any of the K = 24 cells (HbO/HbR × 3 ROIs × 4 delays) reaches the
smallest Q whose null tail p satisfies K·p ≤ 1 %; by the union bound (valid
however the cells depend on each other) a correct pipeline fails with
probability ≤ 1 % over seeds (0.88 % here: Q ≥ 13.4, P = 3.68e-4 per cell).

That the check can fail: the same pipeline on a study *with* a modality
effect (spatial loads 3, 1.5 and 0 per s of delay, no collapse, 1 µM per unit
of recruitment) reaches the bound.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest
from threadpoolctl import threadpool_limits

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
from _null_study import (  # noqa: E402
    Timing,
    analyse_null_study,
    friedman_null_sf,
    null_study_config,
    simulate_null_study,
)

QUICK = Timing(baseline_s=10.0, trial_s=(20.0, 20.0), rest_s=20.0, end_rest_s=20.0)
SFREQ_HZ = 4.0
N_PARTICIPANTS = 10
N_EFFECT = 6
CELLS = 2 * 3 * 4  # chromophores x ROIs x delays
FALSE_FAILURE = 0.01


def friedman_bound(n: int, cells: int = CELLS, level: float = FALSE_FAILURE) -> tuple[float, float]:
    """Smallest attainable Q with cells · P(Q ≥ Q*) ≤ level, and that tail P."""
    q, sf = friedman_null_sf(n)
    i = int(np.argmax(cells * sf <= level))
    return float(q[i]), float(sf[i])


def _study(tmp_path_factory, name, n, **kw):
    cfg = null_study_config(seed=20261213, participants=n, sfreq_hz=SFREQ_HZ, **kw)
    with threadpool_limits(limits=1):  # one BLAS thread: CI runs two test workers on 2 cores
        folder = simulate_null_study(cfg, tmp_path_factory.mktemp(name) / "study",
                                     timing=QUICK, order="random")
        return analyse_null_study(folder)


@pytest.fixture(scope="module")
def null_study(tmp_path_factory):
    return _study(tmp_path_factory, "null", N_PARTICIPANTS)


def test_exact_friedman_null_matches_published_tables():
    """Friedman's table (k = 3; Siegel & Castellan 1988, Table M; Hollander et al. 2014)."""
    q, sf = friedman_null_sf(3)
    assert sf[np.isclose(q, 6.0)][0] == pytest.approx(0.028, abs=5e-4)
    q, sf = friedman_null_sf(4)
    assert sf[np.isclose(q, 6.5)][0] == pytest.approx(0.042, abs=5e-4)
    assert sf[np.isclose(q, 8.0)][0] == pytest.approx(0.0046, abs=5e-5)
    assert friedman_bound(N_PARTICIPANTS) == pytest.approx((13.4, 3.684e-4), rel=1e-3)


def test_null_study_gives_every_test(null_study):
    t = null_study.tests
    assert len(null_study.measures) == N_PARTICIPANTS * 12 * 3 * 2
    fr, pw = t[t["test"] == "friedman"], t[t["test"] == "wilcoxon"]
    assert len(fr) == CELLS and len(pw) == 3 * CELLS
    assert (fr["n"] == N_PARTICIPANTS).all() and (pw["n"] == N_PARTICIPANTS).all()
    assert np.isfinite(fr["statistic"]).all() and (pw["p_adj"] >= pw["p"] - 1e-12).all()


def test_null_study_has_no_modality_effect(null_study):
    t = null_study.tests
    q_star, _ = friedman_bound(N_PARTICIPANTS)
    fr = t[t["test"] == "friedman"]
    worst = fr.loc[fr["statistic"].idxmax()]
    assert worst["statistic"] < q_star, (
        f"Friedman Q = {worst['statistic']:.2f} >= {q_star} in {worst['measure']} "
        f"{worst['roi']} at {worst['delay']} s: a modality effect in a null study")


def test_the_check_fails_on_a_study_with_a_modality_effect(tmp_path_factory):
    res = _study(tmp_path_factory, "effect", N_EFFECT,
                 spatial_load_per_s={"egocentric": 3.0, "haptic": 1.5, "exocentric": 0.0},
                 workload={"capacity_mean": 50.0, "hbo_per_unit_uM": 1.0})
    fr = res.tests[res.tests["test"] == "friedman"]
    assert fr["statistic"].max() >= friedman_bound(N_EFFECT)[0]
