"""The paper's figures 4, 5 and 6 (V-B, V-C) as PNG and PDF.

- Fig. 4: trajectory RMSE by delay × modality, bars of the mean with SD error
  bars and brackets over the significant BH contrasts;
- Fig. 5: heatmap over ROI × modality pair (rows) × delay (columns) of the
  BH-adjusted p (−log10, warm = significant) and of the effect size r;
- Fig. 6: boxplots of HbO β per modality at the delay holding the smallest
  BH-adjusted p (the delay with significant effects when there are any), for
  the ROIs with significant contrasts there (every ROI if none), with
  significance brackets giving BH p and r.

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
from matplotlib.figure import Figure

from ..config.stats import StatsConfig
from ..io import atomic_path
from ..stats import check_measures
from ._render import MODALITY_ABBREV, fmt_delay, fmt_p, modality_rank
from .tables import PAIR_TESTS, RMSE_MEASURE, sort_tests

logger = logging.getLogger(__name__)

__all__ = ["fig4_rmse", "fig5_heatmap", "fig6_boxplots", "write_figures"]

#: One colour per modality (colour-blind safe, Okabe–Ito).
MODALITY_COLORS = {"egocentric": "#0072B2", "haptic": "#E69F00", "exocentric": "#009E73"}
HBO_MEASURE = "hbo_beta"
_RC = {"svg.hashsalt": "nirsflow", "font.size": 9, "axes.spines.top": False,
       "axes.spines.right": False}
_PNG_DPI = 150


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


def _significant(tests: pd.DataFrame, measure: str, roi: str, delay: float,
                 alpha: float) -> pd.DataFrame:
    """Significant pairwise rows, narrowest pair first (so that brackets nest)."""
    sel = ((tests["measure"] == measure) & (tests["roi"] == roi) & (tests["delay"] == delay)
           & tests["test"].isin(PAIR_TESTS) & (tests["p_adj"] < alpha))
    sig = tests[sel]
    span = (sig["b"].map(modality_rank) - sig["a"].map(modality_rank)).abs()
    return sig.assign(_span=span).sort_values("_span", kind="mergesort").drop(columns="_span")


def fig4_rmse(measures: pd.DataFrame, tests: pd.DataFrame, *, alpha: float = 0.05) -> Figure | None:
    """Fig. 4: RMSE mean ± SD (ddof = 1) per delay (groups) and modality (bars).

    Returns None when ``measures`` holds no ``rmse_m``.
    """
    m = check_measures(measures)
    sub = m[m["measure"] == RMSE_MEASURE]
    if sub.empty:
        return None
    t = sort_tests(tests)
    delays = sorted(set(sub["delay"]))
    mods = sorted(set(sub["modality"]), key=modality_rank)
    width = 0.8 / len(mods)
    fig = Figure(figsize=(6.0, 3.6))
    FigureCanvasAgg(fig)
    ax = fig.add_subplot()
    stats = sub.groupby(["delay", "modality"])["value"].agg(["mean", lambda v: v.std(ddof=1)])
    stats.columns = ["mean", "sd"]
    top = float(np.nanmax(stats["mean"] + stats["sd"].fillna(0)))
    for j, mod in enumerate(mods):
        x = np.arange(len(delays)) + (j - (len(mods) - 1) / 2) * width
        mean = [stats.loc[(d, mod), "mean"] if (d, mod) in stats.index else np.nan for d in delays]
        sd = [stats.loc[(d, mod), "sd"] if (d, mod) in stats.index else np.nan for d in delays]
        ax.bar(x, mean, width=width * 0.95, yerr=sd, capsize=3, label=mod.capitalize(),
               color=MODALITY_COLORS.get(mod, "grey"), error_kw={"linewidth": 0.8})
    step = 0.1 * top
    for i, d in enumerate(delays):
        for k, (_, r) in enumerate(_significant(t, RMSE_MEASURE, "", d, alpha).iterrows()):
            xa, xb = (i + (mods.index(c) - (len(mods) - 1) / 2) * width for c in (r["a"], r["b"]))
            _bracket(ax, xa, xb, top * 1.03 + k * step, step * 0.3, f"p {fmt_p(r['p_adj'])}")
    ax.set_xticks(np.arange(len(delays)), [fmt_delay(d) for d in delays])
    ax.set_xlabel("Communication delay")
    ax.set_ylabel("Trajectory RMSE (m)")
    ax.set_ylim(0, top * 1.45)
    ax.legend(frameon=False, ncols=len(mods), loc="upper left")
    ax.set_title("Trajectory deviation from the centerline (mean ± SD)")
    fig.tight_layout()
    return fig


def _pair_grid(t: pd.DataFrame, column: str) -> tuple[np.ndarray, list[str], list[float]]:
    """(rows = ROI × pair, columns = delay) grid of ``column`` for the HbO pairwise tests."""
    pairs = t[(t["measure"] == HBO_MEASURE) & t["test"].isin(PAIR_TESTS)]
    delays = sorted(set(pairs["delay"].dropna()))
    keys = (pairs[["roi", "a", "b"]].drop_duplicates()
            .assign(_a=lambda f: f["a"].map(modality_rank), _b=lambda f: f["b"].map(modality_rank))
            .sort_values(["roi", "_a", "_b"], kind="mergesort"))
    labels, grid = [], np.full((len(keys), len(delays)), np.nan)
    for i, (roi, a, b) in enumerate(keys[["roi", "a", "b"]].itertuples(index=False)):
        labels.append(f"{roi} · {MODALITY_ABBREV.get(a, a)}–{MODALITY_ABBREV.get(b, b)}")
        row = pairs[(pairs["roi"] == roi) & (pairs["a"] == a) & (pairs["b"] == b)]
        for j, d in enumerate(delays):
            v = row.loc[row["delay"] == d, column]
            if len(v):
                grid[i, j] = float(v.iloc[0])
    return grid, labels, delays


def fig5_heatmap(tests: pd.DataFrame, *, alpha: float = 0.05) -> Figure | None:
    """Fig. 5: −log10 BH-adjusted p (left) and effect size r (right), ROI × pair × delay.

    Cells are annotated with the value; significant cells (p_adj < alpha)
    carry an asterisk. Returns None without HbO pairwise tests.
    """
    t = sort_tests(tests)
    p_adj, labels, delays = _pair_grid(t, "p_adj")
    if not labels:
        return None
    r, _, _ = _pair_grid(t, "effect_size")
    logp = -np.log10(np.clip(p_adj, 1e-300, 1.0))
    fig = Figure(figsize=(8.0, 1.2 + 0.32 * len(labels)))
    FigureCanvasAgg(fig)
    axes = fig.subplots(1, 2, sharey=True)
    vmax_p = max(3.0, float(np.nanmax(logp)) if np.isfinite(logp).any() else 3.0)
    vmax_r = max(0.8, float(np.nanmax(r)) if np.isfinite(r).any() else 0.8)
    panels = ((axes[0], logp, p_adj, "−log10 p (BH)", vmax_p, "p"),
              (axes[1], r, r, "effect size r", vmax_r, "r"))
    for ax, shown, raw, title, vmax, kind in panels:
        im = ax.imshow(np.ma.masked_invalid(shown), cmap="YlOrRd", vmin=0, vmax=vmax,
                       aspect="auto")
        for (i, j), v in np.ndenumerate(raw):
            if not np.isfinite(v):
                continue
            text = (f"{v:.3f}" if v >= 0.001 else "<.001") if kind == "p" else f"{v:.2f}"
            if p_adj[i, j] < alpha:
                text += "*"
            ax.text(j, i, text, ha="center", va="center", fontsize=6.5,
                    color="white" if shown[i, j] > 0.6 * vmax else "black")
        ax.set_xticks(range(len(delays)), [fmt_delay(d) for d in delays])
        ax.set_yticks(range(len(labels)), labels)
        ax.set_title(title)
        ax.spines[:].set_visible(False)
        fig.colorbar(im, ax=ax, shrink=0.8)
    fig.suptitle(f"HbO pairwise contrasts (* p_adj < {alpha:g})")
    fig.tight_layout()
    return fig


def _focus_delay(t: pd.DataFrame) -> float | None:
    """The delay of the smallest finite BH-adjusted p among the HbO pairwise tests."""
    pairs = t[(t["measure"] == HBO_MEASURE) & t["test"].isin(PAIR_TESTS)
              & np.isfinite(t["p_adj"])]
    if pairs.empty:
        return None
    return float(pairs.sort_values(["p_adj", "delay"], kind="mergesort")["delay"].iloc[0])


def fig6_boxplots(
    measures: pd.DataFrame, tests: pd.DataFrame, *, alpha: float = 0.05
) -> Figure | None:
    """Fig. 6: HbO β per modality at the focus delay, one panel per ROI, with brackets.

    The focus delay holds the smallest BH-adjusted p of the HbO pairwise
    tests (so it is a delay with significant effects whenever one exists).
    Panels: the ROIs with a significant contrast at that delay, or every ROI
    if none has. Each bracket gives the contrast's BH p and r. Returns None
    without HbO tests.
    """
    m = check_measures(measures)
    t = sort_tests(tests)
    delay = _focus_delay(t)
    if delay is None:
        return None
    hbo = m[(m["measure"] == HBO_MEASURE) & (m["delay"] == delay)]
    rois = sorted(set(hbo["roi"]))
    sig_rois = [r for r in rois if not _significant(t, HBO_MEASURE, r, delay, alpha).empty]
    rois = sig_rois or rois
    mods = sorted(set(hbo["modality"]), key=modality_rank)
    fig = Figure(figsize=(2.8 * len(rois) + 0.6, 3.6))
    FigureCanvasAgg(fig)
    axes = np.atleast_1d(fig.subplots(1, len(rois), squeeze=False)[0])
    for ax, roi in zip(axes, rois):
        cell = hbo[hbo["roi"] == roi]
        data = [cell.loc[cell["modality"] == mod, "value"].to_numpy() for mod in mods]
        box = ax.boxplot(data, positions=range(len(mods)), widths=0.55, patch_artist=True,
                         showfliers=False, medianprops={"color": "black"})
        for patch, mod in zip(box["boxes"], mods):
            patch.set_facecolor(MODALITY_COLORS.get(mod, "grey"))
            patch.set_alpha(0.55)
        for k, vals in enumerate(data):  # points spread evenly, no random jitter
            offs = np.linspace(-0.15, 0.15, len(vals)) if len(vals) > 1 else np.zeros(len(vals))
            ax.scatter(k + offs, vals, s=8, color="black", alpha=0.6, linewidths=0, zorder=3)
        finite = np.concatenate([v for v in data if len(v)]) if any(len(v) for v in data) else []
        lo, hi = (float(np.min(finite)), float(np.max(finite))) if len(finite) else (0.0, 1.0)
        span = (hi - lo) or 1.0
        sig = _significant(t, HBO_MEASURE, roi, delay, alpha)
        for k, (_, r) in enumerate(sig.iterrows()):
            xa, xb = mods.index(r["a"]), mods.index(r["b"])
            _bracket(ax, xa, xb, hi + span * (0.06 + 0.14 * k), span * 0.03,
                     f"p {fmt_p(r['p_adj'])}, r = {r['effect_size']:.2f}")
        ax.set_ylim(lo - 0.05 * span, hi + span * (0.12 + 0.14 * max(len(sig), 1)))
        ax.set_xticks(range(len(mods)), [mod.capitalize() for mod in mods])
        ax.set_title(roi)
        ax.axhline(0.0, color="grey", linewidth=0.5, linestyle=":")
    axes[0].set_ylabel("HbO GLM β")
    fig.suptitle(f"HbO β at {fmt_delay(delay)} delay (brackets: BH-adjusted p, r)")
    fig.tight_layout()
    return fig


def write_figures(
    measures: pd.DataFrame,
    tests: pd.DataFrame,
    outdir: str | os.PathLike,
    *,
    config: StatsConfig | None = None,
) -> dict[str, Path]:
    """Draw Fig. 4, 5 and 6 and write each as PNG and PDF into ``outdir``.

    Parameters
    ----------
    measures : DataFrame
        The tidy measures table.
    tests : DataFrame
        ``nirsflow.stats.run_tests(measures, config)``.
    outdir : path
        Folder to write into (created if needed), e.g. ``RESULTS/figures``.
    config : StatsConfig, optional
        Only ``alpha`` is used (significance of a contrast: ``p_adj < alpha``).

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
            ("fig4_rmse", lambda: fig4_rmse(measures, tests, alpha=alpha)),
            ("fig5_heatmap", lambda: fig5_heatmap(tests, alpha=alpha)),
            ("fig6_boxplots", lambda: fig6_boxplots(measures, tests, alpha=alpha)),
        ):
            fig = make()
            if fig is None:
                logger.info("%s skipped: its measures are not in the table", stem)
                continue
            written |= _save(fig, outdir, stem)
    return written
