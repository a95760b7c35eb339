"""Group statistics of the paper (IV-D, V): RM-ANOVA, Friedman, Wilcoxon + BH, effect sizes.

The tests are pingouin's, scipy's and statsmodels'; this package arranges
them as the paper does and returns one tidy table (``tests.csv``). See
``docs/statistics.md``.
"""

from ._design import (
    MEASURES_COLUMNS,
    MODALITIES,
    TESTS_COLUMNS,
    check_measures,
    measures_columns,
    tests_columns,
)
from ._mixed import MIXED_COLUMNS, mixed_group_model
from ._omnibus import AnovaEffect, FriedmanResult, friedman, rm_anova, shapiro
from ._order import ORDER_COLUMNS, order_tests
from ._pairwise import PairResult, bh_adjust, effect_size_label, paired_t, wilcoxon_r
from ._run_tests import run_tests

__all__ = [
    "MEASURES_COLUMNS",
    "MIXED_COLUMNS",
    "MODALITIES",
    "ORDER_COLUMNS",
    "TESTS_COLUMNS",
    "AnovaEffect",
    "FriedmanResult",
    "PairResult",
    "bh_adjust",
    "check_measures",
    "measures_columns",
    "mixed_group_model",
    "tests_columns",
    "effect_size_label",
    "order_tests",
    "friedman",
    "paired_t",
    "rm_anova",
    "run_tests",
    "shapiro",
    "wilcoxon_r",
]
