"""A mixed-effects group model of the ROI betas, beside the per-delay tests.

The paper tests the modalities at each delay with Friedman / Wilcoxon on the
participants' ROI betas. The alternative here is the linear mixed model of
MNE-NIRS's group-level tutorial (``plot_12_group_glm``: first-level β with
condition fixed and participant random, ``statsmodels`` ``mixedlm``), per ROI
and chroma:

    value ~ 0 + C(cell),   random intercept per participant   (cell means)
    value ~ C(f₁) * C(f₂), random intercept per participant   (factorial)

fitted by REML. The cell-means fit gives each condition's group β with its
Wald z test against 0 (is there activation?); the factorial fit gives Wald χ²
tests of each factor and their interaction (``wald_test_terms``). Every
participant's cells enter, so a participant with a missing cell still counts
(the RM-ANOVA and Friedman drop them).
"""

from __future__ import annotations

import logging
import warnings

import numpy as np
import pandas as pd

from ..config.design import PAPER_DESIGN, DesignConfig

logger = logging.getLogger(__name__)

__all__ = ["MIXED_COLUMNS", "mixed_group_model"]

#: Columns of ``mixed_model.csv``.
MIXED_COLUMNS: tuple[str, ...] = (
    "measure", "roi", "model", "term", "coef", "se", "statistic", "df", "p", "ci_low", "ci_high",
    "n_participants", "n_obs",
)

#: Measures the model is fitted to (the ROI betas).
FNIRS_MEASURES = ("hbo_beta", "hbr_beta")


def _cell(df: pd.DataFrame, names: list[str]) -> pd.Series:
    return df[names].astype(str).agg("/".join, axis=1)


def _fit_one(g: pd.DataFrame, names: list[str]) -> list[dict]:
    import statsmodels.formula.api as smf

    rows: list[dict] = []
    n_part = g["participant"].nunique()
    base = {"n_participants": n_part, "n_obs": len(g)}
    g = g.assign(cell=_cell(g, names), participant=g["participant"].astype(str))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        cells = smf.mixedlm("value ~ 0 + C(cell)", g, groups=g["participant"]).fit(reml=True)
        ci = cells.conf_int()
        for term in cells.fe_params.index:
            rows.append({**base, "model": "cell_means", "term": term[len("C(cell)[") : -1],
                         "coef": cells.fe_params[term], "se": cells.bse_fe[term],
                         "statistic": cells.tvalues[term], "df": np.nan,
                         "p": cells.pvalues[term], "ci_low": ci.loc[term, 0],
                         "ci_high": ci.loc[term, 1]})
        formula = "value ~ " + " * ".join(f"C({n})" for n in names)
        fact = smf.mixedlm(formula, g, groups=g["participant"]).fit(reml=True)
        wald = fact.wald_test_terms(scalar=True).table
    for term, r in wald.iterrows():
        if term == "Intercept":
            continue
        label = term.replace("C(", "").replace(")", "").replace(":", "*")
        rows.append({**base, "model": "factorial", "term": label, "coef": np.nan,
                     "se": np.nan, "statistic": float(r["statistic"]), "df": float(r["df_constraint"]),
                     "p": float(r["pvalue"]), "ci_low": np.nan, "ci_high": np.nan})
    return rows


def mixed_group_model(
    measures: pd.DataFrame, design: DesignConfig = PAPER_DESIGN
) -> pd.DataFrame:
    """Mixed-effects group model of each ROI beta measure.

    Parameters
    ----------
    measures : DataFrame
        The tidy measures table (``participant``, the design's factors,
        ``measure``, ``roi``, ``value``); only ``hbo_beta`` / ``hbr_beta`` rows
        are used.
    design : DesignConfig
        The within-subject factors.

    Returns
    -------
    DataFrame
        Columns :data:`MIXED_COLUMNS`. ``model`` is ``cell_means`` (``term`` a
        cell, ``coef`` its group β, ``statistic`` the Wald z against 0, 95 % CI)
        or ``factorial`` (``term`` a factor or interaction, ``statistic`` the
        Wald χ² with ``df``). An ROI with fewer than 3 participants or a model
        statsmodels cannot fit gives no rows (logged).
    """
    names = design.names
    rows: list[dict] = []
    m = measures[measures["measure"].isin(FNIRS_MEASURES)]
    for (measure, roi), g in m.groupby(["measure", "roi"], sort=False):
        g = g[np.isfinite(g["value"].astype(float))]
        if g["participant"].nunique() < 3 or g["value"].std() == 0:
            logger.warning("mixed model: %s %s skipped (fewer than 3 participants or no variance)",
                           measure, roi)
            continue
        try:
            fitted = _fit_one(g, names)
        except (np.linalg.LinAlgError, ValueError) as exc:
            logger.warning("mixed model: %s %s could not be fitted (%s)", measure, roi, exc)
            continue
        rows += [{"measure": measure, "roi": roi, **r} for r in fitted]
    return pd.DataFrame(rows, columns=list(MIXED_COLUMNS))
