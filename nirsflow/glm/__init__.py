"""First-level GLM of fNIRS haemoglobin (paper IV-D): design matrix with a
canonical HRF, drift and short-separation regressors; OLS, AR(p) and AR-IRLS
(Barker, Aarabi & Huppert 2013) solvers; contrasts; a design-matrix plot.
"""

from __future__ import annotations

from ._ar import fit_ar, fit_ar_coefficients
from ._arirls import fit_ar_irls, satterthwaite_dof
from ._config_io import load_glm_config
from ._design import drift_regressors, events_table, make_design_matrix
from ._fit import fit_glm, solve
from ._hrf import condition_regressors
from ._ols import SolverResult, fit_ols
from ._plot import plot_design_matrix
from ._presets import preprocess_config_for
from ._results import RESULT_COLUMNS, GLMResult
from ._short import design_groups

__all__ = [
    "RESULT_COLUMNS",
    "GLMResult",
    "SolverResult",
    "condition_regressors",
    "design_groups",
    "drift_regressors",
    "events_table",
    "fit_ar",
    "fit_ar_coefficients",
    "fit_ar_irls",
    "fit_glm",
    "fit_ols",
    "load_glm_config",
    "make_design_matrix",
    "plot_design_matrix",
    "preprocess_config_for",
    "satterthwaite_dof",
    "solve",
]
