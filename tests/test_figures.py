"""Figures 4, 5, 6: content drawn from the data, files written, deterministic bytes."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from matplotlib.colors import LogNorm
from numpy.testing import assert_allclose
from test_tables import make_measures

from nirsflow.report.figures import (
    fig4_rmse,
    fig5_heatmap,
    fig6_boxplots,
    figure_captions,
    write_figures,
)
from nirsflow.report.tables import write_tables
from nirsflow.stats import MODALITIES, run_tests


@pytest.fixture(scope="module")
def study():
    m = make_measures(n=12, seed=5)
    return m, run_tests(m)


def test_fig4_bars_are_means_with_sd_errorbars(study):
    m, tests = study
    fig = fig4_rmse(m, tests)
    ax = fig.axes[0]
    heights = sorted(round(p.get_height(), 12) for p in ax.patches)
    rm = m[m.measure == "rmse_m"]
    means = rm.groupby(["delay", "modality"])["value"].mean()
    assert_allclose(heights, sorted(means.round(12)), rtol=1e-9)
    # each error bar spans mean ± SD (ddof = 1)
    sds = rm.groupby(["delay", "modality"])["value"].std(ddof=1)
    spans = []
    for container in ax.containers:
        if hasattr(container, "lines") and container.lines[2]:
            for seg in container.lines[2][0].get_segments():
                spans.append((seg[1][1] - seg[0][1]) / 2)
    assert_allclose(sorted(spans), sorted(sds), rtol=1e-9)
    assert [t.get_text() for t in ax.get_legend().get_texts()] == [x.capitalize() for x in MODALITIES]


def test_fig5_grid_holds_p_adj_and_r(study):
    _, tests = study
    fig = fig5_heatmap(tests)
    ax_p, ax_r = fig.axes[0], fig.axes[1]  # then the two colour bars
    labels = [t.get_text() for t in ax_p.get_yticklabels()]
    assert labels[:3] == ["APFC · Ego–Hap", "APFC · Ego–Exo", "APFC · Hap–Exo"]
    row = tests[(tests.roi == "APFC") & (tests.delay == 0.5) & (tests.test == "wilcoxon")
                & (tests.a == "haptic")].iloc[0]
    grid_p = ax_p.images[0].get_array()
    grid_r = ax_r.images[0].get_array()
    assert_allclose(grid_p[2, 2], row.p_adj)  # the colour is p_adj itself (log norm)
    assert isinstance(ax_p.images[0].norm, LogNorm)
    assert_allclose(grid_r[2, 2], row.effect_size)
    texts = {t.get_text() for t in ax_r.texts}
    assert f"{row.effect_size:.2f}*" in texts  # significant cell starred


def _cell_texts(ax) -> dict[tuple[int, int], str]:
    return {(round(t.get_position()[1]), round(t.get_position()[0])): t.get_text()
            for t in ax.texts}


def test_fig5_cells_print_the_p_adj_and_r_of_tests_csv(study, tmp_path):
    """Every cell's text is the BH-adjusted p (left) or r (right) of its row in tests.csv."""
    m, tests = study
    write_tables(m, tests, tmp_path)
    csv = pd.read_csv(tmp_path / "tests.csv", keep_default_na=False, na_values=[""])
    fig = fig5_heatmap(tests)
    ax_p, ax_r = fig.axes[0], fig.axes[1]
    rows = [t.get_text() for t in ax_p.get_yticklabels()]
    cols = [t.get_text() for t in ax_p.get_xticklabels()]
    assert cols == ["0.0", "0.2", "0.5", "1.0"]
    assert ax_p.get_xlabel() == "Communication delay (s)"
    abbrev = {"Ego": "egocentric", "Hap": "haptic", "Exo": "exocentric"}
    got_p, got_r = _cell_texts(ax_p), _cell_texts(ax_r)
    assert len(got_p) == len(rows) * len(cols) == 24
    for i, label in enumerate(rows):
        roi, pair = label.split(" · ")
        a, b = (abbrev[x] for x in pair.split("–"))
        for j, delay in enumerate(cols):
            r = csv[(csv.measure == "hbo_beta") & (csv.roi == roi) & (csv.a == a)
                    & (csv.b == b) & np.isclose(csv.delay, float(delay))
                    & (csv.test == "wilcoxon")].iloc[0]
            star = "*" if r.p_adj < 0.05 else ""
            p_text = "<.001" if r.p_adj < 0.001 else f"{r.p_adj:.3f}"
            assert got_p[(i, j)] == p_text + star, (label, delay)
            assert got_r[(i, j)] == f"{r.effect_size:.2f}" + star, (label, delay)
    bars = [a for a in fig.axes[2:]]
    assert [b.get_ylabel() for b in bars] == ["p (BH), log scale", "r = |Z|/√N"]
    assert not [t for t in fig.texts if t.get_gid() == "note"]  # effects exist: no note


def test_fig5_and_fig6_say_when_nothing_is_significant():
    m = make_measures(n=10, seed=9, hbo_effect=0.0, with_behaviour=False)
    tests = run_tests(m)
    assert (tests.loc[tests.test == "wilcoxon", "p_adj"] >= 0.05).all()
    for fig in (fig5_heatmap(tests), fig6_boxplots(m, tests)):
        notes = [t.get_text() for t in fig.texts if t.get_gid() == "note"]
        assert len(notes) == 1 and notes[0].startswith("No contrast significant"), notes
    smallest = tests.loc[tests.test == "wilcoxon", "p_adj"].min()
    (note,) = [t.get_text() for t in fig5_heatmap(tests).texts if t.get_gid() == "note"]
    assert f"smallest p_adj = {smallest:.3f}" in note


def test_fig6_points_are_the_participants_betas_in_umol_per_l(study):
    m, tests = study
    fig = fig6_boxplots(m, tests)
    ax = fig.axes[0]
    assert ax.get_ylabel() == "HbO GLM β (µmol/L)"
    points = np.concatenate([c.get_offsets()[:, 1] for c in ax.collections])
    cell = m[(m.measure == "hbo_beta") & (m.roi == "APFC") & (m.delay == 0.5)]
    expect = np.concatenate([cell.loc[cell.modality == mod, "value"].to_numpy()
                             for mod in MODALITIES]) * 1e6
    assert_allclose(points, expect, rtol=1e-12)


def test_every_axis_has_its_unit(study):
    m, tests = study
    ax4 = fig4_rmse(m, tests).axes[0]
    assert (ax4.get_xlabel(), ax4.get_ylabel()) == ("Communication delay (s)",
                                                    "Trajectory RMSE (m)")
    assert fig5_heatmap(tests).axes[1].get_xlabel() == "Communication delay (s)"
    assert fig6_boxplots(m, tests).axes[0].get_ylabel().endswith("(µmol/L)")


def test_captions_follow_the_papers_figure_titles(study):
    _, tests = study
    caps = figure_captions(tests)
    assert caps["fig4_rmse"].startswith("Figure 4. Trajectory deviation (RMSE, m) from the "
                                        "centerline across delay levels")
    assert caps["fig5_heatmap"].startswith("Figure 5. Heatmap of BH-adjusted p-values")
    assert "at 0.5 s delay" in caps["fig6_boxplots"]  # the focus delay of this result


def test_fig6_focus_delay_and_brackets(study):
    m, tests = study
    fig = fig6_boxplots(m, tests)
    assert "0.5 s" in fig._suptitle.get_text()
    assert [ax.get_title() for ax in fig.axes] == ["APFC"]  # only ROI with effects
    sig = tests[(tests.roi == "APFC") & (tests.delay == 0.5) & (tests.test == "wilcoxon")
                & (tests.p_adj < 0.05)]
    assert len(sig) == 2
    texts = {t.get_text() for t in fig.axes[0].texts}
    for _, r in sig.iterrows():
        p = "p < 0.001" if r.p_adj < 0.001 else f"p = {r.p_adj:.3f}"
        assert f"{p}, r = {r.effect_size:.2f}" in texts


def test_fig6_without_effects_uses_smallest_p_and_all_rois():
    m = make_measures(n=10, seed=9, hbo_effect=0.0, with_behaviour=False)
    tests = run_tests(m)
    pairs = tests[tests.test == "wilcoxon"]
    assert (pairs.p_adj >= 0.05).all()
    best = pairs.sort_values("p_adj").iloc[0].delay
    fig = fig6_boxplots(m, tests)
    assert f"{best:.1f} s" in fig._suptitle.get_text()
    assert [ax.get_title() for ax in fig.axes] == ["APFC", "RDLPFC"]


def test_write_figures_files_deterministic(study, tmp_path):
    m, tests = study
    a = write_figures(m, tests, tmp_path / "a")
    b = write_figures(m, tests, tmp_path / "b")
    assert set(a) == {f"{s}.{e}" for s in ("fig4_rmse", "fig5_heatmap", "fig6_boxplots")
                      for e in ("png", "pdf")}
    for name, path in a.items():
        data = path.read_bytes()
        assert data.startswith(b"\x89PNG" if name.endswith(".png") else b"%PDF")
        assert data == b[name].read_bytes(), name
    assert b"CreationDate" not in a["fig4_rmse.pdf"].read_bytes()


def test_figures_skip_absent_measures():
    m = make_measures(n=6, with_behaviour=False)
    tests = run_tests(m)
    assert fig4_rmse(m, tests) is None
    assert fig5_heatmap(tests) is not None
    hbo_free = m[m.measure != "hbo_beta"]
    assert fig5_heatmap(tests[tests.measure != "hbo_beta"]) is None
    assert fig6_boxplots(hbo_free, tests[tests.measure != "hbo_beta"]) is None
