"""Group statistics parameters (paper IV-D, V). Owned by the statistics work (issue 4)."""

from __future__ import annotations

from typing import Literal

from pydantic import Field, model_validator

from ._base import StrictModel


class StatsConfig(StrictModel):
    """Which tests, alpha, FDR method and effect-size labels.

    Attributes
    ----------
    alpha : float, default=0.05
        Significance level for BH-adjusted p-values (paper V: "BH adjusted to
        control the false discovery rate at α = 0.05"). A contrast is
        significant when ``p_adj < alpha``.
    tests : {"nonparametric", "auto", "parametric"}, default="nonparametric"
        Which per-delay tests to run. ``"nonparametric"`` is the paper's
        choice (V: "pairwise post-hoc comparisons were evaluated using
        nonparametric tests"): Friedman + Wilcoxon signed-rank everywhere.
        ``"auto"`` uses the parametric path (one-way RM-ANOVA + paired t)
        at a delay where Shapiro–Wilk does not reject normality in any of
        that delay's modality cells, else the nonparametric one (paper IV-D).
        ``"parametric"`` always uses the parametric path. The 3 × 4 RM-ANOVA
        is always run. The choice made is recorded per test in ``tests.csv``.
    fdr : {"bh"}, default="bh"
        Multiple-comparison adjustment over the pairwise tests of one delay
        (Benjamini & Hochberg 1995).
    effect_size_thresholds : tuple of 3 floats, default=(0.1, 0.3, 0.5)
        Lower bounds of the labels small / medium / large for r = |Z|/√N
        (and Kendall's W); below the first, "negligible" (Cohen 1988).
    np2_thresholds : tuple of 3 floats, default=(0.01, 0.06, 0.14)
        The same labels for partial η² of the RM-ANOVA (Cohen 1988).
    normality_alpha : float, default=0.05
        Shapiro–Wilk rejects normality of a cell when its p < this.
    wilcoxon_p : {"asymptotic", "exact", "auto"}, default="asymptotic"
        How scipy computes the Wilcoxon p-value. Z (for r) always comes from
        the normal approximation; the default keeps p and r consistent.
    continuity_correction : bool, default=False
        Continuity correction of the Wilcoxon normal approximation.
    mixed_model : bool, default=False
        Also fit the mixed-effects group model of the ROI betas (condition
        fixed, participant random; ``nirsflow.stats.mixed_group_model``, as
        MNE-NIRS's group tutorial), an alternative to the per-delay tests,
        written to ``tables/mixed_model.csv`` and ``tables/table_mixed_model.*``.
    """

    alpha: float = Field(0.05, gt=0.0, lt=1.0)
    tests: Literal["nonparametric", "auto", "parametric"] = "nonparametric"
    fdr: Literal["bh"] = "bh"
    effect_size_thresholds: tuple[float, float, float] = (0.1, 0.3, 0.5)
    np2_thresholds: tuple[float, float, float] = (0.01, 0.06, 0.14)
    normality_alpha: float = Field(0.05, gt=0.0, lt=1.0)
    wilcoxon_p: Literal["asymptotic", "exact", "auto"] = "asymptotic"
    continuity_correction: bool = False
    mixed_model: bool = False

    @model_validator(mode="after")
    def _thresholds_increase(self) -> StatsConfig:
        for name in ("effect_size_thresholds", "np2_thresholds"):
            t = getattr(self, name)
            if not (0.0 <= t[0] < t[1] < t[2]):
                raise ValueError(f"{name} must be increasing and non-negative, got {t}")
        return self
