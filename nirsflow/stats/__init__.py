"""Group statistics of the paper (IV-D, V): RM-ANOVA, Friedman, Wilcoxon + BH, effect sizes.

The tests are pingouin's, scipy's and statsmodels'; this package arranges
them as the paper does and returns one tidy table (``tests.csv``). See
``docs/statistics.md``.
"""

from ._design import MEASURES_COLUMNS, MODALITIES, TESTS_COLUMNS, check_measures
from ._omnibus import AnovaEffect, FriedmanResult, friedman, rm_anova, shapiro
from ._pairwise import PairResult, bh_adjust, effect_size_label, paired_t, wilcoxon_r
from ._run_tests import run_tests

__all__ = [
    "MEASURES_COLUMNS",
    "MODALITIES",
    "TESTS_COLUMNS",
    "AnovaEffect",
    "FriedmanResult",
    "PairResult",
    "bh_adjust",
    "check_measures",
    "effect_size_label",
    "friedman",
    "paired_t",
    "rm_anova",
    "run_tests",
    "shapiro",
    "wilcoxon_r",
]
