"""The paper's figures 4, 5 and 6 (V-B, V-C) as PNG and PDF.

- Fig. 4: trajectory RMSE by delay × modality, bars of the mean with SD error
  bars and brackets over the significant BH contrasts;
- Fig. 5: heatmap over ROI × modality pair (rows) × delay (columns) of the
  BH-adjusted p (cells print p_adj; the colour is the same p_adj on a log
  scale, warm = small) and of the effect size r (cells print r, coloured by r);
- Fig. 6: boxplots of HbO β (µmol/L, the GLM's mol/L × 10⁶) per modality at
  the delay holding the smallest BH-adjusted p (the delay with significant
  effects when there are any), for the ROIs with significant contrasts there
  (every ROI if none), with significance brackets giving BH p and r.

When no contrast is significant, Fig. 4–6 say so in the figure. Every axis
carries its unit. :func:`figure_captions` gives each figure's caption, after
the paper's figure titles.

Every function takes the study's ``design`` (default the paper's modality ×
delay): "modality" is its first factor (compared pairwise), "delay" its second
(a one-factor design draws one group / one column / no focus level).

Figures are drawn on ``matplotlib.figure.Figure`` objects (Agg canvas, no
pyplot state) and saved deterministically: ``svg.hashsalt`` fixed, PDF
``CreationDate`` dropped, so the same input gives the same bytes.
"""

from __future__ import annotations

import logging
import os
from pathlib import Path

import matplotlib as mpl
import numpy as np
import pandas as pd
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.colors import LogNorm
from matplotlib.figure import Figure

from ..config.design import PAPER_DESIGN, DesignConfig, Factor
from ..config.stats import StatsConfig
from ..io import atomic_path
from ..stats import check_measures
from ._render import MODALITY_ABBREV, fmt_p
from .tables import PAIR_TESTS, RMSE_MEASURE, sort_tests

logger = logging.getLogger(__name__)

__all__ = ["BETA_SCALE", "BETA_UNIT", "figure_captions", "fig4_rmse", "fig5_heatmap",
           "fig6_boxplots", "write_figures"]

#: One colour per modality (colour-blind safe, Okabe–Ito); other designs cycle the palette.
MODALITY_COLORS = {"egocentric": "#0072B2", "haptic": "#E69F00", "exocentric": "#009E73"}
_PALETTE = ("#0072B2", "#E69F00", "#009E73", "#CC79A7", "#56B4E9", "#D55E00", "#F0E442")
HBO_MEASURE = "hbo_beta"
#: Fig. 6 plots β × BETA_SCALE: the GLM's β is in mol/L per unit regressor (a block
#: longer than the HRF has a regressor plateau of 1, docs/glm.md), printed in µmol/L.
BETA_SCALE, BETA_UNIT = 1e6, "µmol/L"
_RC = {"svg.hashsalt": "nirsflow", "font.size": 9, "axes.spines.top": False,
       "axes.spines.right": False}
_PNG_DPI = 150
#: Fig. 5's p colour scale: p_adj from 1 down to this (log scale).
_P_FLOOR = 1e-4


def _save(fig: Figure, outdir: Path, stem: str) -> dict[str, Path]:
    """Write ``stem``.png and ``stem``.pdf atomically, without time stamps."""
    out = {}
    for ext, meta in (("png", {"Software": None}), ("pdf", {"CreationDate": None})):
        dest = outdir / f"{stem}.{ext}"
        with atomic_path(dest) as tmp:
            fig.savefig(tmp, format=ext, dpi=_PNG_DPI, metadata=meta)
        out[dest.name] = dest
    return out


def _bracket(ax: Axes, x1: float, x2: float, y: float, h: float, text: str) -> None:
    """A significance bracket from x1 to x2 at height y with ``text`` above it."""
    ax.plot([x1, x1, x2, x2], [y, y + h, y + h, y], color="black", linewidth=0.8)
    ax.text((x1 + x2) / 2, y + h, text, ha="center", va="bottom", fontsize=7)


def _note(fig: Figure, text: str) -> None:
    """A one-line note at the figure's foot (e.g. that no contrast is significant)."""
    fig.text(0.5, 0.01, text, ha="center", va="bottom", fontsize=7.5, style="italic",
             color="#444444", gid="note")


def _color(mod, comp: Factor) -> str:
    if mod in MODALITY_COLORS:
        return MODALITY_COLORS[mod]
    return _PALETTE[comp.rank(mod) % len(_PALETTE)]


def _token(comp: Factor, level) -> str:
    """A level as the tests table writes it in ``a``/``b``."""
    return level if isinstance(level, str) else comp.token(level)


def _level_of(comp: Factor, token: str):
    """The level a tests-table token names (numbers parsed)."""
    return comp.parse(token) if comp.numeric else token


def _by_levels(df: pd.DataFrame, design: DesignConfig) -> list:
    by = design.by
    if by is None:
        return [None]
    present = set(df[by.name].dropna()) - {""}
    return sorted(present) if by.numeric else [lv for lv in by.levels if lv in present]


def _at(df: pd.DataFrame, design: DesignConfig, level) -> pd.Series:
    if design.by is None:
        return pd.Series(True, index=df.index)
    return df[design.by.name] == level


def _by_label(design: DesignConfig) -> str:
    """The second factor's axis label with its unit: ``Communication delay (s)``."""
    by = design.by
    if by is None:
        return ""
    name = "Communication delay" if design == PAPER_DESIGN else by.name.replace("_", " ").capitalize()
    return f"{name} ({by.unit})" if by.unit else name


def _by_tick(design: DesignConfig, level) -> str:
    by = design.by
    if by is None:
        return ""
    return by.fmt(level).removesuffix(f" {by.unit}") if by.unit else by.title(level)


def _significant(tests: pd.DataFrame, measure: str, roi: str, level, alpha: float,
                 design: DesignConfig = PAPER_DESIGN) -> pd.DataFrame:
    """Significant pairwise rows, narrowest pair first (so that brackets nest)."""
    comp = design.compared
    sel = ((tests["measure"] == measure) & (tests["roi"] == roi) & _at(tests, design, level)
           & tests["test"].isin(PAIR_TESTS) & (tests["p_adj"] < alpha))
    sig = tests[sel]
    rank = lambda s: s.map(lambda v: comp.rank(_level_of(comp, v)))  # noqa: E731
    span = (rank(sig["b"]) - rank(sig["a"])).abs()
    return sig.assign(_span=span).sort_values("_span", kind="mergesort").drop(columns="_span")


def _comp_levels(df: pd.DataFrame, comp: Factor) -> list:
    present = set(df[comp.name])
    return sorted(present) if comp.numeric else [lv for lv in comp.levels if lv in present]


def fig4_rmse(measures: pd.DataFrame, tests: pd.DataFrame, *, alpha: float = 0.05,
              design: DesignConfig = PAPER_DESIGN) -> Figure | None:
    """Fig. 4: RMSE mean ± SD (ddof = 1) per delay (groups) and modality (bars).

    Bars are ``ax.patches`` (one per cell, modality-major), error bars the
    containers' line collections; brackets mark ``p_adj < alpha``. Returns
    None when ``measures`` holds no ``rmse_m``.
    """
    m = check_measures(measures, design)
    sub = m[m["measure"] == RMSE_MEASURE]
    if sub.empty:
        return None
    comp = design.compared
    t = sort_tests(tests, design)
    delays = _by_levels(sub, design)
    mods = _comp_levels(sub, comp)
    width = 0.8 / len(mods)
    fig = Figure(figsize=(6.0, 3.8))
    FigureCanvasAgg(fig)
    ax = fig.add_subplot()
    keys = [comp.name] if design.by is None else [design.by.name, comp.name]
    stats = sub.groupby(keys)["value"].agg(["mean", lambda v: v.std(ddof=1)])
    stats.columns = ["mean", "sd"]

    def key(d, mod):
        return mod if design.by is None else (d, mod)

    top = float(np.nanmax(stats["mean"] + stats["sd"].fillna(0)))
    for j, mod in enumerate(mods):
        x = np.arange(len(delays)) + (j - (len(mods) - 1) / 2) * width
        mean = [stats.loc[key(d, mod), "mean"] if key(d, mod) in stats.index else np.nan
                for d in delays]
        sd = [stats.loc[key(d, mod), "sd"] if key(d, mod) in stats.index else np.nan
              for d in delays]
        ax.bar(x, mean, width=width * 0.95, yerr=sd, capsize=3, label=comp.title(mod),
               color=_color(mod, comp), error_kw={"linewidth": 0.8})
    step = 0.1 * top
    n_sig = 0
    for i, d in enumerate(delays):
        for k, (_, r) in enumerate(_significant(t, RMSE_MEASURE, "", d, alpha, design).iterrows()):
            xa, xb = (i + (mods.index(_level_of(comp, c)) - (len(mods) - 1) / 2) * width
                      for c in (r["a"], r["b"]))
            _bracket(ax, xa, xb, top * 1.03 + k * step, step * 0.3, f"p {fmt_p(r['p_adj'])}")
            n_sig += 1
    ax.set_xticks(np.arange(len(delays)), [_by_tick(design, d) for d in delays])
    if design.by is not None:
        ax.set_xlabel(_by_label(design))
    ax.set_ylabel("Trajectory RMSE (m)")
    ax.set_ylim(0, top * 1.45)
    ax.legend(frameon=False, ncols=len(mods), loc="upper left")
    ax.set_title("Trajectory deviation from the centerline (mean ± SD)")
    if n_sig == 0:
        _note(fig, f"No pairwise contrast significant (BH-adjusted p < {alpha:g}).")
    fig.tight_layout(rect=(0, 0.04, 1, 1))
    return fig


def _pair_label(roi: str, a: str, b: str, comp: Factor) -> str:
    def short(v: str) -> str:
        return MODALITY_ABBREV.get(v) or comp.title(_level_of(comp, v))
    return f"{roi} · {short(a)}–{short(b)}"


def _pair_grid(t: pd.DataFrame, column: str, design: DesignConfig = PAPER_DESIGN
               ) -> tuple[np.ndarray, list[str], list]:
    """(rows = ROI × pair, columns = delay) grid of ``column`` for the HbO pairwise tests."""
    comp = design.compared
    pairs = t[(t["measure"] == HBO_MEASURE) & t["test"].isin(PAIR_TESTS)]
    delays = _by_levels(pairs, design)
    rank = lambda v: comp.rank(_level_of(comp, v))  # noqa: E731
    keys = (pairs[["roi", "a", "b"]].drop_duplicates()
            .assign(_a=lambda f: f["a"].map(rank), _b=lambda f: f["b"].map(rank))
            .sort_values(["roi", "_a", "_b"], kind="mergesort"))
    labels, grid = [], np.full((len(keys), len(delays)), np.nan)
    for i, (roi, a, b) in enumerate(keys[["roi", "a", "b"]].itertuples(index=False)):
        labels.append(_pair_label(roi, a, b, comp))
        row = pairs[(pairs["roi"] == roi) & (pairs["a"] == a) & (pairs["b"] == b)]
        for j, d in enumerate(delays):
            v = row.loc[_at(row, design, d), column]
            if len(v):
                grid[i, j] = float(v.iloc[0])
    return grid, labels, delays


def fmt_cell_p(p: float) -> str:
    """A Fig. 5 p cell: ``0.034``, ``<.001``."""
    return f"{p:.3f}" if p >= 0.001 else "<.001"


def fig5_heatmap(tests: pd.DataFrame, *, alpha: float = 0.05,
                 design: DesignConfig = PAPER_DESIGN) -> Figure | None:
    """Fig. 5: BH-adjusted p (left) and effect size r (right), ROI × pair × delay.

    The left panel's cells print p_adj (three decimals, ``<.001`` below) and
    are coloured by the same p_adj on a log scale (its colour bar is labelled
    in p); the right panel's cells print r and are coloured by r.
    Significant cells (p_adj < alpha) carry an asterisk; when none is, a note
    says so. Returns None without HbO pairwise tests.
    """
    t = sort_tests(tests, design)
    p_adj, labels, delays = _pair_grid(t, "p_adj", design)
    if not labels:
        return None
    r, _, _ = _pair_grid(t, "effect_size", design)
    fig = Figure(figsize=(9.0, max(3.0, 1.6 + 0.32 * len(labels))))
    FigureCanvasAgg(fig)
    axes = fig.subplots(1, 2, sharey=True)
    vmax_r = max(0.8, float(np.nanmax(r)) if np.isfinite(r).any() else 0.8)
    p_shown = np.clip(p_adj, _P_FLOOR, 1.0)
    panels = ((axes[0], p_shown, p_adj, "BH-adjusted p", "p (BH), log scale",
               LogNorm(vmin=_P_FLOOR, vmax=1.0), "YlOrRd_r"),
              (axes[1], r, r, "Effect size r", "r = |Z|/√N", None, "YlOrRd"))
    for ax, shown, raw, title, bar_label, norm, cmap in panels:
        kw = {"norm": norm} if norm is not None else {"vmin": 0, "vmax": vmax_r}
        im = ax.imshow(np.ma.masked_invalid(shown), cmap=cmap, aspect="auto", **kw)
        for (i, j), v in np.ndenumerate(raw):
            if not np.isfinite(v):
                continue
            text = fmt_cell_p(v) if norm is not None else f"{v:.2f}"
            if p_adj[i, j] < alpha:
                text += "*"
            dark = (v < 10 ** (np.log10(_P_FLOOR) * 0.6)) if norm is not None else v > 0.6 * vmax_r
            ax.text(j, i, text, ha="center", va="center", fontsize=6.5,
                    color="white" if dark else "black")
        ax.set_xticks(range(len(delays)), [_by_tick(design, d) for d in delays])
        if design.by is not None:
            ax.set_xlabel(_by_label(design))
        ax.set_title(title)
        ax.spines[:].set_visible(False)
        bar = fig.colorbar(im, ax=ax, shrink=0.8)
        bar.set_label(bar_label)
        if norm is not None:
            ticks = [1.0, 0.1, 0.05, 0.01, 0.001, _P_FLOOR]
            bar.set_ticks(ticks, labels=[f"{x:g}" for x in ticks])
    axes[0].set_yticks(range(len(labels)), labels)
    axes[0].set_ylabel(f"ROI · {design.compared.name.replace('_', ' ')} pair")
    fig.suptitle(f"HbO pairwise contrasts (* p_adj < {alpha:g})")
    if not (p_adj < alpha).any():
        _note(fig, f"No contrast significant (BH-adjusted p < {alpha:g}); smallest p_adj = "
                   f"{np.nanmin(p_adj):.3f}." if np.isfinite(p_adj).any() else
                   "No contrast could be computed.")
    fig.tight_layout(rect=(0, 0.04, 1, 1))
    return fig


def _focus_delay(t: pd.DataFrame, design: DesignConfig = PAPER_DESIGN):
    """The delay of the smallest finite BH-adjusted p among the HbO pairwise tests.

    None when there is no such test; for a one-factor design, ``"all"``.
    """
    pairs = t[(t["measure"] == HBO_MEASURE) & t["test"].isin(PAIR_TESTS)
              & np.isfinite(t["p_adj"])]
    if pairs.empty:
        return None
    if design.by is None:
        return "all"
    return pairs.sort_values(["p_adj", design.by.name], kind="mergesort")[design.by.name].iloc[0]


def fig6_boxplots(
    measures: pd.DataFrame, tests: pd.DataFrame, *, alpha: float = 0.05,
    design: DesignConfig = PAPER_DESIGN,
) -> Figure | None:
    """Fig. 6: HbO β (µmol/L) per modality at the focus delay, one panel per ROI, with brackets.

    The focus delay holds the smallest BH-adjusted p of the HbO pairwise
    tests (so it is a delay with significant effects whenever one exists).
    Panels: the ROIs with a significant contrast at that delay, or every ROI
    if none has (and a note says so). Each bracket gives the contrast's BH p
    and r. The points are every participant's β × :data:`BETA_SCALE`
    (``ax.collections``, evenly spread, no jitter). Returns None without HbO
    tests.
    """
    m = check_measures(measures, design)
    t = sort_tests(tests, design)
    comp = design.compared
    delay = _focus_delay(t, design)
    if delay is None:
        return None
    level = None if design.by is None else delay
    hbo = m[(m["measure"] == HBO_MEASURE) & _at(m, design, level)]
    rois = sorted(set(hbo["roi"]))
    sig_rois = [r for r in rois if not _significant(t, HBO_MEASURE, r, level, alpha,
                                                    design).empty]
    rois = sig_rois or rois
    mods = _comp_levels(hbo, comp)
    fig = Figure(figsize=(max(5.6, 2.8 * len(rois) + 0.8), 3.9))
    FigureCanvasAgg(fig)
    axes = np.atleast_1d(fig.subplots(1, len(rois), squeeze=False)[0])
    for ax, roi in zip(axes, rois):
        cell = hbo[hbo["roi"] == roi]
        data = [cell.loc[cell[comp.name] == mod, "value"].to_numpy() * BETA_SCALE
                for mod in mods]
        box = ax.boxplot(data, positions=range(len(mods)), widths=0.55, patch_artist=True,
                         showfliers=False, medianprops={"color": "black"})
        for patch, mod in zip(box["boxes"], mods):
            patch.set_facecolor(_color(mod, comp))
            patch.set_alpha(0.55)
        for k, vals in enumerate(data):  # points spread evenly, no random jitter
            offs = np.linspace(-0.15, 0.15, len(vals)) if len(vals) > 1 else np.zeros(len(vals))
            ax.scatter(k + offs, vals, s=8, color="black", alpha=0.6, linewidths=0, zorder=3)
        finite = np.concatenate([v for v in data if len(v)]) if any(len(v) for v in data) else []
        lo, hi = (float(np.min(finite)), float(np.max(finite))) if len(finite) else (0.0, 1.0)
        span = (hi - lo) or 1.0
        sig = _significant(t, HBO_MEASURE, roi, level, alpha, design)
        for k, (_, r) in enumerate(sig.iterrows()):
            xa, xb = mods.index(_level_of(comp, r["a"])), mods.index(_level_of(comp, r["b"]))
            _bracket(ax, xa, xb, hi + span * (0.06 + 0.14 * k), span * 0.03,
                     f"p {fmt_p(r['p_adj'])}, r = {r['effect_size']:.2f}")
        ax.set_ylim(lo - 0.05 * span, hi + span * (0.12 + 0.14 * max(len(sig), 1)))
        ax.set_xticks(range(len(mods)), [comp.title(mod) for mod in mods])
        ax.set_xlabel(comp.name.replace("_", " ").capitalize())
        ax.set_title(roi)
        ax.axhline(0.0, color="grey", linewidth=0.5, linestyle=":")
    axes[0].set_ylabel(f"HbO GLM β ({BETA_UNIT})")
    where = "" if design.by is None else f" at {design.by.fmt(level)}" + (
        " delay" if design == PAPER_DESIGN else "")
    fig.suptitle(f"HbO β{where} (brackets: BH-adjusted p, r)")
    if not sig_rois:
        _note(fig, f"No contrast significant (BH-adjusted p < {alpha:g}): every ROI shown"
                   + ("" if design.by is None else
                      f" at the {design.by.name.replace('_', ' ')} of the smallest p_adj") + ".")
    fig.tight_layout(rect=(0, 0.05, 1, 1))
    return fig


def figure_captions(tests: pd.DataFrame, *, alpha: float = 0.05,
                    design: DesignConfig = PAPER_DESIGN) -> dict[str, str]:
    """Each figure's caption, after the paper's figure titles (Fig. 4–6), for this result.

    Keys are the file stems (``fig4_rmse``, ``fig5_heatmap``, ``fig6_boxplots``).
    """
    comp = design.compared.name.replace("_", " ")
    by = design.by.name.replace("_", " ") if design.by else ""
    across = f" across {by} levels" if by else ""
    t = sort_tests(tests, design)
    focus = _focus_delay(t, design)
    at = "" if focus in (None, "all") else f" at {design.by.fmt(focus)}" + (
        " delay" if design == PAPER_DESIGN else "")
    cells = f"ROI × {by} × pairwise" if by else "ROI × pairwise"
    return {
        "fig4_rmse": f"Figure 4. Trajectory deviation (RMSE, m) from the centerline{across}, "
                     f"by {comp}. Bars: mean; error bars: standard deviation; brackets: "
                     f"pairwise contrasts with BH-adjusted p < {alpha:g}.",
        "fig5_heatmap": f"Figure 5. Heatmap of BH-adjusted p-values (left; colour on a log "
                        f"scale, warm = small) and effect sizes r (right) for all {cells} "
                        f"comparisons of HbO β; * marks p_adj < {alpha:g}.",
        "fig6_boxplots": f"Figure 6. Boxplots of HbO GLM β ({BETA_UNIT}){at} per {comp}, for "
                         "the ROIs with significant effects (every ROI when none is). "
                         "Brackets show BH-adjusted p-values and effect sizes (r).",
    }


def write_figures(
    measures: pd.DataFrame,
    tests: pd.DataFrame,
    outdir: str | os.PathLike,
    *,
    config: StatsConfig | None = None,
    design: DesignConfig = PAPER_DESIGN,
) -> dict[str, Path]:
    """Draw Fig. 4, 5 and 6 and write each as PNG and PDF into ``outdir``.

    Parameters
    ----------
    measures : DataFrame
        The tidy measures table.
    tests : DataFrame
        ``nirsflow.stats.run_tests(measures, config, design)``.
    outdir : path
        Folder to write into (created if needed), e.g. ``RESULTS/figures``.
    config : StatsConfig, optional
        Only ``alpha`` is used (significance of a contrast: ``p_adj < alpha``).
    design : DesignConfig, default the paper's

    Returns
    -------
    dict of str to Path
        File name → path: ``fig4_rmse``, ``fig5_heatmap``, ``fig6_boxplots``
        (``.png`` and ``.pdf`` each), for the figures whose measures are present.
    """
    alpha = (StatsConfig() if config is None else config).alpha
    outdir = Path(outdir)
    written: dict[str, Path] = {}
    with mpl.rc_context(_RC):
        for stem, make in (
            ("fig4_rmse", lambda: fig4_rmse(measures, tests, alpha=alpha, design=design)),
            ("fig5_heatmap", lambda: fig5_heatmap(tests, alpha=alpha, design=design)),
            ("fig6_boxplots", lambda: fig6_boxplots(measures, tests, alpha=alpha,
                                                    design=design)),
        ):
            fig = make()
            if fig is None:
                logger.debug("%s skipped: its measures are not in the table", stem)
                continue
            written |= _save(fig, outdir, stem)
    return written
