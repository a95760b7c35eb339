"""Issue 13 point 3: the mixed-effects group model of the ROI betas
(``nirsflow.stats.mixed_group_model``), checked against closed forms and pingouin."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pingouin as pg
from numpy.testing import assert_allclose

from nirsflow.config.design import DesignConfig, Factor
from nirsflow.report.tables import write_mixed_model_table
from nirsflow.stats import MIXED_COLUMNS, mixed_group_model


def _measures(seed: int, n: int = 12, effect=(0.0, 0.5, 1.0)) -> pd.DataFrame:
    rng = np.random.default_rng(seed)
    rows = []
    for p in range(n):
        subject = rng.normal(0.0, 1.0)  # random intercept
        for level, eff in zip(("a", "b", "c"), effect):
            rows.append({"participant": f"sub-{p:02d}", "load": level, "measure": "hbo_beta",
                         "roi": "L", "value": (subject + eff + rng.normal(0, 0.5)) * 1e-6})
    return pd.DataFrame(rows)


DESIGN = DesignConfig(factors=(Factor(name="load", levels=("a", "b", "c")),))


def test_balanced_cell_means_are_the_sample_means_and_wald_is_the_rm_anova_f():
    m = _measures(1)
    out = mixed_group_model(m, DESIGN)
    assert list(out.columns) == list(MIXED_COLUMNS)
    cells = out[out.model == "cell_means"].set_index("term")
    means = m.groupby("load")["value"].mean()
    # balanced data, REML random intercept: the GLS cell estimates are the sample means
    assert_allclose(cells.loc[list(means.index), "coef"], means.to_numpy(), rtol=1e-6)
    # and the Wald chi2 / df of the factor equals the one-way RM-ANOVA F (compound symmetry)
    fact = out[out.model == "factorial"].iloc[0]
    aov = pg.rm_anova(m.assign(value=m.value * 1e6), dv="value", within="load",
                      subject="participant")
    assert fact["term"] == "load" and fact["df"] == 2
    assert_allclose(fact["statistic"] / fact["df"], aov["F"].iloc[0], rtol=1e-4)
    assert (cells["n_participants"] == 12).all()


def test_null_effects_are_not_significant_and_a_large_one_is():
    null = mixed_group_model(_measures(2, effect=(0, 0, 0)), DESIGN)
    strong = mixed_group_model(_measures(3, effect=(0, 2.0, 4.0)), DESIGN)
    assert null[null.model == "factorial"]["p"].iloc[0] > 0.05
    assert strong[strong.model == "factorial"]["p"].iloc[0] < 1e-6


def test_table_files(tmp_path):
    out = mixed_group_model(_measures(4), DESIGN)
    written = write_mixed_model_table(out, tmp_path)
    assert {"mixed_model.csv", "table_mixed_model.md", "table_mixed_model.tex"} <= set(written)
    md = (tmp_path / "table_mixed_model.md").read_text()
    assert "χ²(2)" in md and "cell means" in md
