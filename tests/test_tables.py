"""Tables I, RMSE, II and the tidy CSVs: cell values, text, files, determinism."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from numpy.testing import assert_allclose

from nirsflow.report.tables import table1, table2, write_tables
from nirsflow.stats import MEASURES_COLUMNS, MODALITIES, TESTS_COLUMNS, run_tests

DELAYS = (0.0, 0.2, 0.5, 1.0)
# Designed cell means and SDs: (measure, delay, modality) → (mean, sd)
BEHAVIOUR = {"completion_time_s": (102.42, 3.06), "average_speed_m_s": (0.975, 0.029),
             "collision_rate_pct": (0.022, 0.051), "rmse_m": (0.31, 0.15)}


def _standardised(rng, n):
    """n draws with sample mean exactly 0 and sample SD (ddof=1) exactly 1."""
    z = rng.normal(size=n)
    return (z - z.mean()) / z.std(ddof=1)


def make_measures(n=12, seed=0, hbo_effect=2.5, with_behaviour=True):
    """Behaviour with known cell mean ± SD; HbO with an exocentric shift at 0.5 s in APFC."""
    rng = np.random.default_rng(np.random.SeedSequence(seed))
    rows = []
    if with_behaviour:
        for measure, (mu, sd) in BEHAVIOUR.items():
            for i, d in enumerate(DELAYS):
                for j, m in enumerate(MODALITIES):
                    mean, s = mu * (1 + 0.05 * i + 0.01 * j), sd * (1 + 0.1 * j)
                    for k, v in enumerate(mean + s * _standardised(rng, n)):
                        rows.append((f"s{k:02d}", m, d, measure, "", v))
    for roi in ("APFC", "RDLPFC"):
        base = rng.normal(0, 1, n)
        for d in DELAYS:
            for m in MODALITIES:
                shift = hbo_effect if (roi == "APFC" and d == 0.5 and m == "exocentric") else 0.0
                for k in range(n):
                    rows.append((f"s{k:02d}", m, d, "hbo_beta", roi,
                                 base[k] + rng.normal() + shift))
    return pd.DataFrame(rows, columns=list(MEASURES_COLUMNS))


@pytest.fixture(scope="module")
def study():
    m = make_measures()
    return m, run_tests(m)


def test_table1_cells_are_numpy_mean_sd(study):
    m, _ = study
    t1 = table1(m)
    assert list(t1.columns) == ["Delay", "Modality", "Completion Time (s)",
                                "Average Speed (m/s)", "Collision Rate (%)"]
    assert len(t1) == 12
    for (measure, title, dec) in (("completion_time_s", "Completion Time (s)", 2),
                                  ("average_speed_m_s", "Average Speed (m/s)", 3),
                                  ("collision_rate_pct", "Collision Rate (%)", 3)):
        mu, sd = BEHAVIOUR[measure]
        for i, d in enumerate(DELAYS):
            for j, mod in enumerate(MODALITIES):
                v = m[(m.measure == measure) & (m.delay == d) & (m.modality == mod)]["value"]
                expect = f"{np.mean(v):.{dec}f} ± {np.std(v, ddof=1):.{dec}f}"
                # the data hold the designed mean and SD
                assert_allclose([np.mean(v), np.std(v, ddof=1)],
                                [mu * (1 + 0.05 * i + 0.01 * j), sd * (1 + 0.1 * j)], rtol=1e-12)
                cell = t1[(t1.Delay == f"{d:.1f} s") & (t1.Modality == mod.capitalize())][title]
                assert cell.item() == expect


def test_table2_lists_injected_contrasts(study):
    _, tests = study
    t2 = table2(tests)
    apfc = t2[(t2["Region of Interest (ROI)"] == "Anterior Prefrontal Cortex (APFC)")
              & (t2.Delay == "0.5 s")]
    contrasts = list(apfc["Significant pairwise contrasts (BH-FDR)"])
    sel = tests[(tests.roi == "APFC") & (tests.delay == 0.5) & (tests.test == "wilcoxon")]
    for a in ("egocentric", "haptic"):
        row = sel[(sel.a == a) & (sel.b == "exocentric")].iloc[0]
        assert row.p_adj < 0.05
        text = f"{a.capitalize()} < Exocentric (p = {row.p_adj:.3f})"
        assert text in contrasts
        eff = apfc[apfc["Significant pairwise contrasts (BH-FDR)"] == text]["Effect size (r)"]
        assert eff.item() == f"{row.effect_size:.3f} ({row.label.capitalize()})"
    fr = tests[(tests.roi == "APFC") & (tests.delay == 0.5) & (tests.test == "friedman")].iloc[0]
    assert apfc["Main effect"].iloc[0].startswith(f"χ²(2) = {fr.statistic:.2f}, p ")
    # a delay without significant contrasts reads "none"
    rd = t2[(t2["Region of Interest (ROI)"].str.contains("RDLPFC")) & (t2.Delay == "0.0 s")]
    assert rd["Significant pairwise contrasts (BH-FDR)"].item() == "none"


def test_write_tables_files_and_formats(study, tmp_path):
    m, tests = study
    out = write_tables(m, tests, tmp_path / "tables")
    stems = ("table1_behaviour", "table_rmse", "table2_hbo")
    expect = {"measures.csv", "tests.csv"} | {f"{s}.{e}" for s in stems for e in ("csv", "md", "tex")}
    assert set(out) == expect
    for p in out.values():
        assert p.is_file() and p.stat().st_size > 0
    assert not [p for p in (tmp_path / "tables").iterdir() if p.name.startswith(".")]
    tcsv = pd.read_csv(out["tests.csv"], keep_default_na=False)
    assert list(tcsv.columns) == list(TESTS_COLUMNS)
    anova = tcsv[tcsv.test.str.startswith("rm_anova:")]
    assert (anova.delay == "").all() and len(anova) == 3 * 6  # 4 behavioural + 2 ROIs
    mcsv = pd.read_csv(out["measures.csv"], keep_default_na=False)
    assert list(mcsv.columns) == list(MEASURES_COLUMNS)
    assert len(mcsv) == len(m)
    assert (mcsv[mcsv.measure == "rmse_m"]["roi"] == "").all()
    tex = out["table1_behaviour.tex"].read_text()
    assert r"Collision Rate (\%)" in tex and r"$\pm$" in tex and r"\toprule" in tex
    md = out["table1_behaviour.md"].read_text().splitlines()
    rows = [ln for ln in md if ln.startswith("|")]
    assert len(rows) == 2 + 12 and all(ln.count("|") == 6 for ln in rows)
    assert rows[3].startswith("|  | Haptic")  # repeated delay blanked


def test_csvs_byte_identical_across_runs_and_row_order(tmp_path):
    m = make_measures(n=8, seed=3)
    a = write_tables(m, run_tests(m), tmp_path / "a")
    shuffled = m.sample(frac=1.0, random_state=1)
    b = write_tables(shuffled, run_tests(shuffled), tmp_path / "b")
    for name in a:
        assert a[name].read_bytes() == b[name].read_bytes(), name


def test_only_present_measures_are_tabled(tmp_path):
    m = make_measures(n=8, with_behaviour=False)
    out = write_tables(m, run_tests(m), tmp_path)
    assert set(out) == {"measures.csv", "tests.csv", "table2_hbo.csv", "table2_hbo.md",
                        "table2_hbo.tex"}


def test_contrast_direction_comes_from_the_signed_ranks():
    """W+ − W− < 0 (b tends to exceed a) gives "a < b" even where the Hodges–Lehmann
    estimate is positive (small skewed samples); without rank_diff, the estimate decides."""
    from nirsflow.report._render import fmt_contrast

    row = pd.Series({"a": "egocentric", "b": "haptic", "estimate": 0.3, "rank_diff": -4.0,
                     "p_adj": 0.01})
    assert fmt_contrast(row).startswith("Egocentric < Haptic")
    assert fmt_contrast(row.drop("rank_diff")).startswith("Haptic < Egocentric")
    assert fmt_contrast(pd.concat([row.drop("rank_diff"), pd.Series({"rank_diff": 0.0})])
                        ).startswith("Egocentric ≠ Haptic")
