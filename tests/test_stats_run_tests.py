"""run_tests on injected effects, missing cells, the auto choice, and the table contract."""

from __future__ import annotations

import logging
import math

import numpy as np
import pandas as pd
import pytest
from numpy.testing import assert_allclose
from scipy import stats as sps

from nirsflow.config import StatsConfig, validate_config
from nirsflow.errors import UserError
from nirsflow.stats import MODALITIES, TESTS_COLUMNS, check_measures, run_tests

DELAYS = (0.0, 0.2, 0.5, 1.0)


def make_measures(
    n: int = 30, *, effect: float = 0.0, at_delay: float = 0.5, seed: int = 7,
    outcomes=(("hbo_beta", "APFC"),), noise=None,
) -> pd.DataFrame:
    """Participants × modality × delay with an injected exocentric shift at one delay.

    value = subject offset + noise + effect·[modality = exocentric and delay = at_delay]
    """
    rng = np.random.default_rng(np.random.SeedSequence(seed))
    draw = noise or (lambda size: rng.normal(size=size))
    rows = []
    for measure, roi in outcomes:
        offsets = rng.normal(0, 2.0, n)
        for i in range(n):
            for m in MODALITIES:
                for d in DELAYS:
                    v = offsets[i] + float(draw(1)[0])
                    if m == "exocentric" and d == at_delay:
                        v += effect
                    rows.append((f"p{i:02d}", m, d, measure, roi, v))
    return pd.DataFrame(rows, columns=["participant", "modality", "delay", "measure", "roi", "value"])


def _pairs(tests: pd.DataFrame) -> pd.DataFrame:
    return tests[tests["test"].isin(["wilcoxon", "paired_t"])]


def test_injected_effect_found_at_its_delay_only():
    tests = run_tests(make_measures(effect=2.0, at_delay=0.5))
    assert list(tests.columns) == list(TESTS_COLUMNS)
    pairs = _pairs(tests)
    assert set(pairs["test"]) == {"wilcoxon"}
    sig = pairs[pairs["p_adj"] < 0.05]
    # detected: exocentric against both others at 0.5 s, and nothing else
    assert sorted(zip(sig["delay"], sig["a"], sig["b"])) == [
        (0.5, "egocentric", "exocentric"), (0.5, "haptic", "exocentric")]
    assert (sig["estimate"] < 0).all()  # a − b < 0: exocentric higher
    assert (sig["label"] == "large").all()
    fr = tests[tests["test"] == "friedman"].set_index("delay")
    assert fr.loc[0.5, "p"] < 0.001
    assert (fr.drop(index=0.5)["p"] > 0.05).all()
    inter = tests[tests["test"] == "rm_anova:modality*delay"].iloc[0]
    assert math.isnan(inter["delay"]) and inter["p"] < 0.001
    assert inter["df1"] == 6 and inter["df2"] == 6 * 29 and 0 < inter["eps"] <= 1


def test_no_effect_nothing_significant():
    tests = run_tests(make_measures(effect=0.0, seed=11))
    assert (_pairs(tests)["p_adj"] >= 0.05).all()


def test_rows_per_outcome_and_values_against_scipy():
    m = make_measures(n=12, effect=1.0, outcomes=(("hbo_beta", "APFC"), ("hbo_beta", "X1"),
                                                   ("rmse_m", "")))
    tests = run_tests(m)
    for (_, _), g in tests.groupby(["measure", "roi"]):
        # 3 ANOVA effects + 4 delays × (3 Shapiro + 1 Friedman + 3 pairs)
        assert len(g) == 3 + 4 * 7
    row = tests[(tests.roi == "X1") & (tests.delay == 0.5) & (tests.test == "wilcoxon")
                & (tests.a == "haptic")].iloc[0]
    cell = m[(m.roi == "X1") & (m.delay == 0.5)].pivot(index="participant", columns="modality",
                                                       values="value")
    ref = sps.wilcoxon(cell["haptic"], cell["exocentric"], method="asymptotic")
    assert_allclose([row.statistic, row.p], [ref.statistic, ref.pvalue])
    assert_allclose(row.effect_size, abs(ref.zstatistic) / math.sqrt(12))
    fr = tests[(tests.roi == "X1") & (tests.delay == 0.5) & (tests.test == "friedman")].iloc[0]
    ref = sps.friedmanchisquare(*(cell[c] for c in MODALITIES))
    assert_allclose([fr.statistic, fr.p], [ref.statistic, ref.pvalue])
    assert fr.a == "" and fr.b == "" and fr.df1 == 2
    # BH over the three pairs of that delay
    three = tests[(tests.roi == "X1") & (tests.delay == 0.5) & (tests.test == "wilcoxon")]
    p = three["p"].to_numpy()
    order = np.argsort(p)
    expect = np.minimum.accumulate((p[order] * 3 / np.arange(1, 4))[::-1])[::-1]
    assert_allclose(three["p_adj"].to_numpy()[order], np.minimum(expect, 1))


def test_missing_cells_drop_participant_with_warning(caplog):
    m = make_measures(n=10)
    drop = (m.participant == "p03") & (m.modality == "haptic") & (m.delay == 0.2)
    m = m[~drop]
    with caplog.at_level(logging.WARNING, logger="nirsflow.stats"):
        tests = run_tests(m)
    text = caplog.text
    assert "p03" in text and "RM-ANOVA" in text and "delay 0.2 s omnibus" in text
    anova = tests[tests.test.str.startswith("rm_anova:")]
    assert (anova["n"] == 9).all()
    d02 = tests[tests.delay == 0.2].set_index(["test", "a", "b"])
    assert d02.loc[("friedman", "", ""), "n"] == 9
    assert d02.loc[("wilcoxon", "egocentric", "exocentric"), "n"] == 10  # p03 has both
    assert d02.loc[("wilcoxon", "egocentric", "haptic"), "n"] == 9
    assert (tests[tests.delay == 0.5]["n"] == 10).all()


def test_auto_choice_is_recorded_per_delay():
    rng = np.random.default_rng(5)
    m = make_measures(n=25, seed=2)
    skew = (m.delay == 1.0)
    m.loc[skew, "value"] = rng.lognormal(0, 1.5, int(skew.sum())) ** 2
    tests = run_tests(m, StatsConfig(tests="auto"))
    sw = tests[tests.test == "shapiro"]
    assert (sw[sw.delay == 1.0]["p"] < 0.05).all()
    at = tests[~tests.test.isin(["shapiro"]) & tests.delay.notna()].set_index("delay")
    assert set(at.loc[1.0, "test"]) == {"friedman", "wilcoxon"}
    assert set(at.loc[1.0, "choice"]) == {"auto:non-normal"}
    normal = [d for d in DELAYS if (sw[sw.delay == d]["p"] >= 0.05).all()]
    assert normal  # the Gaussian delays mostly pass Shapiro–Wilk
    for d in normal:
        assert set(at.loc[d, "test"]) == {"rm_anova_oneway", "paired_t"}
        assert set(at.loc[d, "choice"]) == {"auto:normal"}
    forced = run_tests(m, StatsConfig(tests="parametric"))
    assert set(forced.test) - {"shapiro"} == {
        "rm_anova:modality", "rm_anova:delay", "rm_anova:modality*delay", "rm_anova_oneway",
        "paired_t"}
    assert set(run_tests(m).choice) == {"always", "config", ""}


def test_any_rois_measures_and_two_modalities():
    m = make_measures(n=8, outcomes=(("completion_time_s", ""), ("hbr_beta", "Left frontal")))
    m = m[m.modality != "haptic"]
    tests = run_tests(m)
    assert set(tests.roi) == {"", "Left frontal"}
    assert "friedman" not in set(tests.test)  # needs three modalities
    assert set(zip(_pairs(tests).a, _pairs(tests).b)) == {("egocentric", "exocentric")}
    assert "rm_anova:modality*delay" in set(tests.test)


def test_input_not_mutated_and_deterministic():
    m = make_measures(n=10)
    before = m.copy()
    a = run_tests(m)
    pd.testing.assert_frame_equal(m, before)
    pd.testing.assert_frame_equal(a, run_tests(m.sample(frac=1.0, random_state=0)))


def test_contract_violations_are_user_errors():
    m = make_measures(n=4)
    with pytest.raises(UserError, match="lacks column"):
        run_tests(m.drop(columns="roi"))
    bad = m.copy()
    bad.loc[0, "modality"] = "telepathic"
    with pytest.raises(UserError, match="unknown modality telepathic"):
        run_tests(bad)
    with pytest.raises(UserError, match="share a cell"):
        run_tests(pd.concat([m, m.iloc[:1]]))
    # NaN values are missing cells, not errors
    nan = m.copy()
    nan.loc[0, "value"] = np.nan
    assert len(check_measures(nan)) == len(m) - 1


def test_stats_config_defaults_and_validation():
    c = StatsConfig()
    assert (c.alpha, c.tests, c.fdr, c.effect_size_thresholds, c.normality_alpha) == (
        0.05, "nonparametric", "bh", (0.1, 0.3, 0.5), 0.05)
    with pytest.raises(UserError, match="tests"):
        validate_config(StatsConfig, {"tests": "bayesian"})
    with pytest.raises(UserError, match="increasing"):
        validate_config(StatsConfig, {"effect_size_thresholds": [0.5, 0.3, 0.1]})
    with pytest.raises(UserError, match="unknown key"):
        validate_config(StatsConfig, {"alhpa": 0.01})


@pytest.mark.parametrize("tests_kind", ["nonparametric", "parametric"])
def test_degenerate_outcomes_give_nan_rows_not_errors(tests_kind):
    m = make_measures(n=6, outcomes=(("collision_rate_pct", ""), ("hbo_beta", "APFC")))
    m.loc[m.measure == "collision_rate_pct", "value"] = 0.0  # no collisions anywhere
    tests = run_tests(m, StatsConfig(tests=tests_kind))
    zero = tests[tests.measure == "collision_rate_pct"]
    assert len(zero) == 3 + 4 * 7
    assert zero[zero.test != "shapiro"]["statistic"].isna().all()
    assert zero["n"].eq(6).all()
    # two participants: too few for an RM-ANOVA, still one NaN row per effect
    two = run_tests(m[m.participant.isin(["p00", "p01"])], StatsConfig(tests=tests_kind))
    anova = two[two.test.str.startswith("rm_anova")]
    # 2 outcomes × (3 effects + one one-way ANOVA per delay on the parametric path)
    assert len(anova) == 2 * (3 + (4 if tests_kind == "parametric" else 0))
    assert anova["statistic"].isna().all()


def test_paper_design_given_or_not_gives_the_same_table():
    """The default design is the paper's: naming it changes no byte of tests.csv."""
    from nirsflow.config.design import PAPER_DESIGN
    from nirsflow.stats import tests_columns

    m = make_measures()
    a, b = run_tests(m), run_tests(m, design=PAPER_DESIGN)
    pd.testing.assert_frame_equal(a, b)
    assert tuple(a.columns) == tests_columns(PAPER_DESIGN) == TESTS_COLUMNS
