"""Figures 4, 5, 6: content drawn from the data, files written, deterministic bytes."""

from __future__ import annotations

import numpy as np
import pytest
from numpy.testing import assert_allclose
from test_tables import make_measures

from nirsflow.report.figures import fig4_rmse, fig5_heatmap, fig6_boxplots, write_figures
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
    assert_allclose(grid_p[2, 2], -np.log10(row.p_adj))
    assert_allclose(grid_r[2, 2], row.effect_size)
    texts = {t.get_text() for t in ax_r.texts}
    assert f"{row.effect_size:.2f}*" in texts  # significant cell starred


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
