"""Run order as a covariate: a linear mixed model beside the 3 × 4 RM-ANOVA.

A balanced Latin square spreads the conditions over the session's positions,
but practice, fatigue and carry-over still add variance that the RM-ANOVA
leaves in its error term. The alternative here fits, per outcome,

    value ~ C(modality) * C(delay) + run,   random intercept per participant

by REML (``statsmodels`` ``MixedLM``; Bates et al. 2015 for the model class;
an ANCOVA with a within-subject covariate, Maxwell, Delaney & Kelley 2018,
ch. 9) and reports Wald χ² tests of each term (``wald_test_terms``), with
``run`` the trial's position in the session (1…12). ``run`` is linear: a
practice curve that is not linear in the position is only partly removed.
"""

from __future__ import annotations

import logging
import math
import warnings

import numpy as np
import pandas as pd

logger = logging.getLogger(__name__)

__all__ = ["ORDER_COLUMNS", "order_tests"]

#: Columns of ``order_tests.csv``.
ORDER_COLUMNS: tuple[str, ...] = ("measure", "roi", "test", "term", "statistic", "df", "p",
                                  "coef", "n")

_TERMS = {
    "C(modality)": "modality",
    "C(delay)": "delay",
    "C(modality):C(delay)": "modality*delay",
    "run": "run",
}


def _fit(g: pd.DataFrame):
    import statsmodels.formula.api as smf

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        model = smf.mixedlm("value ~ C(modality) * C(delay) + run", g, groups=g["participant"])
        res = model.fit(reml=True)
        wald = res.wald_test_terms(scalar=True)
    return res, wald


def order_tests(measures: pd.DataFrame, runs: pd.DataFrame) -> pd.DataFrame:
    """Wald tests of modality, delay, their interaction and run order, per outcome.

    Parameters
    ----------
    measures : DataFrame
        The tidy measures table (``participant, modality, delay, measure, roi, value``).
    runs : DataFrame
        ``participant, modality, delay, run``: the session position of each
        condition (e.g. the trials table of ``analyse-study``).

    Returns
    -------
    DataFrame
        Columns :data:`ORDER_COLUMNS`: one row per outcome and term
        (``modality``, ``delay``, ``modality*delay``, ``run``); ``test`` is
        ``lmm_order``; ``statistic`` the Wald χ², ``df`` its degrees of
        freedom, ``coef`` the run slope (per position) on the ``run`` row;
        NaN rows where the model cannot be fitted (fewer than 3 participants,
        no variance, a singular fit).
    """
    key = ["participant", "modality", "delay"]
    r = runs[[*key, "run"]].copy()
    r["participant"] = r["participant"].astype(str)
    r["delay"] = r["delay"].astype(float)
    r = r.drop_duplicates(key)
    m = measures.copy()
    m["participant"] = m["participant"].astype(str)
    m["delay"] = m["delay"].astype(float)
    m["roi"] = m["roi"].fillna("").astype(str)
    df = m.merge(r, on=key, how="inner").dropna(subset=["value", "run"])
    rows = []
    for (measure, roi), g in df.groupby(["measure", "roi"], sort=True):
        n = int(g["participant"].nunique())
        fitted = None
        if n >= 3 and np.ptp(g["value"].to_numpy(float)) > 0:
            try:
                fitted = _fit(g.reset_index(drop=True))
            except (ValueError, np.linalg.LinAlgError, ArithmeticError) as err:
                logger.warning("order model of %s %s not computable (%s)", measure, roi, err)
        for term, name in _TERMS.items():
            row = {"measure": measure, "roi": roi, "test": "lmm_order", "term": name,
                   "statistic": math.nan, "df": math.nan, "p": math.nan, "coef": math.nan, "n": n}
            if fitted is not None:
                res, wald = fitted
                table = wald.table
                if term in table.index:
                    row.update(statistic=float(table.loc[term, "statistic"]),
                               df=float(table.loc[term, "df_constraint"]),
                               p=float(table.loc[term, "pvalue"]))
                if name == "run":
                    row["coef"] = float(res.fe_params["run"])
            rows.append(row)
    return pd.DataFrame(rows, columns=list(ORDER_COLUMNS))
