"""nirsflow.compare (the ``nirsflow compare`` command) and studies/subsea-davs/paper_values.toml.

The paper's numbers are checked against the paper's own text (Table I parsed
from the seed file, every claimed p and r found in section V); the simulated
cells against a pandas groupby of ``measures.csv``; the verdict rules on
hand-built tests tables whose verdicts follow from the rules by hand; the
bootstrap's recomputed tests against ``run_tests`` on the same measures.
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

import nirsflow.compare as cmp
from cli.nirsflow_cmd import main as nirsflow_main
from nirsflow.compare._format import PAIRS
from nirsflow.stats import MODALITIES, run_tests

ROOT = Path(__file__).resolve().parents[1]
EXPECTED = ROOT / "studies" / "quick" / "expected"
PAPER_TOML = ROOT / "studies" / "subsea-davs" / "paper_values.toml"


def _main(argv: list[str]) -> int:
    """``nirsflow compare ...`` without the bootstrap unless asked for."""
    extra = [] if "--bootstrap" in argv else ["--bootstrap", "0"]
    return nirsflow_main(["compare", *argv, *extra])


@pytest.fixture(scope="module")
def paper():
    return cmp.load_paper(PAPER_TOML)


@pytest.fixture(scope="module")
def seed_text(seed_paper) -> str:
    """The seed paper (conftest's ``seed_paper``: skipped when it is absent)."""
    return seed_paper.read_text(encoding="utf-8")


# ---------------------------------------------------------------- paper values
def test_paper_values_parse_with_twelve_cells_of_three_measures(paper):
    cells = paper.table1.cells
    assert len(cells) == 12
    assert {(c.delay, c.modality) for c in cells} == {
        (d, m) for d in (0.0, 0.2, 0.5, 1.0) for m in ("egocentric", "haptic", "exocentric")}
    for c in cells:
        for k in ("completion_time_s", "average_speed_m_s", "collision_rate_pct"):
            v = getattr(c, k)
            assert np.isfinite(v.mean) and v.sd >= 0
    assert paper.source.participants == 30 and paper.source.alpha == 0.05
    # a few cells typed by hand from the paper (V-A, Table I; V-B)
    by = {(c.delay, c.modality): c for c in cells}
    assert (by[1.0, "exocentric"].completion_time_s.mean,
            by[1.0, "exocentric"].completion_time_s.sd) == (109.52, 10.67)
    assert by[0.0, "haptic"].average_speed_m_s.mean == 0.979
    assert by[0.5, "egocentric"].collision_rate_pct.sd == 0.175
    assert [(c.modality, c.mean, c.sd) for c in paper.rmse.cells] == [
        ("egocentric", 0.31, 0.15), ("haptic", 0.29, 0.08), ("exocentric", 0.28, 0.08)]


def test_table1_equals_the_papers_table(paper, seed_text):
    """Every Table I cell of the TOML against the table parsed from the paper's text."""
    table = seed_text.split("TABLE I.")[1].split("## B.")[0]
    rows, delay = {}, None
    for line in table.splitlines():
        cols = [c.strip().strip("*") for c in line.strip().strip("|").split("|")]
        if len(cols) != 5 or "±" not in line:
            continue
        if cols[0]:
            delay = float(cols[0].rstrip(" s"))
        rows[delay, cols[1].lower()] = [tuple(float(x) for x in c.split("±")) for c in cols[2:]]
    assert len(rows) == 12
    for c in paper.table1.cells:
        got = [(v.mean, v.sd) for v in (c.completion_time_s, c.average_speed_m_s,
                                        c.collision_rate_pct)]
        assert got == rows[c.delay, c.modality], (c.delay, c.modality)


def test_every_claimed_number_is_in_section_v(paper, seed_text):
    results = seed_text.split("## V. Results")[1].split("# VI.")[0]
    printed = {float(x) for x in re.findall(r"(?:p|r|W|=)\s*[=≥]?\s*\$?\s*(\d+\.\d+)",
                                            results)}
    claimed = [v for c in paper.claims for v in (c.p, c.r, c.statistic, c.effect_size)
               if v is not None]
    assert len(claimed) >= 25
    assert not [v for v in claimed if v not in printed]
    kinds = {c.kind for c in paper.claims}
    assert kinds == {"pair", "omnibus", "omnibus_ns", "none_significant", "delay_effect"}


# ---------------------------------------------------------------- cells
def _groupby(measure: str) -> pd.DataFrame:
    m = pd.read_csv(EXPECTED / "measures.csv")
    m = m[(m["measure"] == measure) & m["value"].notna()]
    return m.groupby(["delay", "modality"])["value"].agg(["mean", "std", "count"])


def test_table1_cells_equal_groupby_of_measures(paper):
    measures, _ = cmp.load_results(EXPECTED)
    t1 = cmp.table1_comparison(measures, paper)
    assert len(t1) == 36
    for measure, sub in t1.groupby("measure"):
        ref = _groupby(measure)
        for r in sub.itertuples():
            mean, sd, n = ref.loc[(r.delay, r.modality)]
            assert r.sim_mean == pytest.approx(mean, rel=1e-12)
            assert r.sim_sd == pytest.approx(sd, rel=1e-12)
            assert r.n == n
            cell = next(c for c in paper.table1.cells
                        if c.delay == r.delay and c.modality == r.modality)
            assert r.paper_mean == getattr(cell, measure).mean
            assert r.ratio == pytest.approx(mean / r.paper_mean, rel=1e-12)


def test_markdown_carries_the_cells():
    text = cmp.compare(EXPECTED, PAPER_TOML)
    ref = _groupby("completion_time_s").loc[(1.0, "exocentric")]
    line = next(x for x in text.splitlines() if x.startswith("| 1.0 s | Exocentric | 109.52"))
    assert f"{ref['mean']:.2f} ± {ref['std']:.2f}" in line
    assert f"| {ref['mean'] / 109.52:.2f} |" in line
    rmse = _groupby("rmse_m").loc[(0.2, "haptic")]
    assert f"| 0.2 s | Haptic | — | {rmse['mean']:.3f} ± {rmse['std']:.3f} |" in text
    for head in ("## (a)", "## (b)", "## (c)", "## (d)", "## (e)", "Summary (all claims): "):
        assert head in text
    assert text == cmp.compare(EXPECTED, PAPER_TOML)


def test_rmse_cells_have_paper_values_at_one_second_only(paper):
    measures, _ = cmp.load_results(EXPECTED)
    rm = cmp.rmse_comparison(measures, paper)
    assert len(rm) == 12
    assert rm.loc[rm["delay"] == 1.0, "paper_mean"].tolist() == [0.31, 0.29, 0.28]
    assert rm.loc[rm["delay"] != 1.0, "paper_mean"].isna().all()
    ref = _groupby("rmse_m")
    assert rm["sim_mean"].to_numpy() == pytest.approx(
        [ref.loc[(d, m), "mean"] for d, m in zip(rm["delay"], rm["modality"])])


# ---------------------------------------------------------------- verdict rules
def _tests(*rows: dict) -> pd.DataFrame:
    base = {"measure": "hbo_beta", "roi": "APFC", "delay": 0.5, "test": "wilcoxon", "a": "",
            "b": "", "statistic": 1.0, "p": np.nan, "p_adj": np.nan, "effect_size": 0.5,
            "n": 30, "df1": np.nan, "df2": np.nan, "estimate": np.nan}
    return pd.DataFrame([{**base, **r} for r in rows])


def _claim(**kw):
    base = {"id": "X", "section": "V-C", "measure": "hbo_beta", "roi": "APFC", "delay": 0.5,
            "kind": "pair", "lower": "egocentric", "higher": "exocentric", "text": "t"}
    return cmp.Claim(**{**base, **kw})


EMPTY = pd.DataFrame(columns=["participant", "modality", "delay", "measure", "roi", "value"])


@pytest.mark.parametrize(("a", "b", "estimate", "p_adj", "verdict"), [
    ("egocentric", "exocentric", -2e-7, 0.01, "reproduced"),        # Ego < Exo, significant
    ("exocentric", "egocentric", 2e-7, 0.01, "reproduced"),         # same, pair stored reversed
    ("egocentric", "exocentric", 2e-7, 0.01, "not reproduced"),     # Exo < Ego, significant
    ("egocentric", "exocentric", 2e-7, 0.40, "not reproduced"),     # reversed, not significant
    ("egocentric", "exocentric", -2e-7, 0.40, "direction only"),    # right way, not significant
    ("egocentric", "exocentric", 0.0, 0.01, "not reproduced"),      # no difference
    ("egocentric", "haptic", -2e-7, 0.01, "not tested"),            # other pair only
])
def test_pair_verdicts(a, b, estimate, p_adj, verdict):
    tests = _tests({"a": a, "b": b, "estimate": estimate, "p": p_adj / 3, "p_adj": p_adj})
    assert cmp.evaluate_claim(_claim(), tests, EMPTY)["verdict"] == verdict


@pytest.mark.parametrize(("kind", "p", "verdict"), [
    ("omnibus", 0.01, "reproduced"), ("omnibus", 0.2, "not reproduced"),
    ("omnibus_ns", 0.2, "reproduced"), ("omnibus_ns", 0.01, "not reproduced"),
])
def test_omnibus_verdicts(kind, p, verdict):
    tests = _tests({"test": "friedman", "statistic": 8.0, "p": p, "effect_size": 0.13,
                    "df1": 2})
    got = cmp.evaluate_claim(_claim(kind=kind, lower=None, higher=None), tests, EMPTY)
    assert got["verdict"] == verdict
    assert got["simulated"].startswith("χ²(2) = 8.00")


def test_none_significant_over_every_roi():
    rows = [{"roi": roi, "a": a, "b": b, "estimate": 1.0, "p_adj": 0.5}
            for roi in ("APFC", "LDLPFC", "RDLPFC") for a, b in PAIRS]
    claim = _claim(kind="none_significant", roi="*", lower=None, higher=None)
    got = cmp.evaluate_claim(claim, _tests(*rows), EMPTY)
    assert got["verdict"] == "reproduced" and "(9 tests)" in got["simulated"]
    rows[7]["p_adj"] = 0.01  # RDLPFC egocentric-exocentric
    got = cmp.evaluate_claim(claim, _tests(*rows), EMPTY)
    assert got["verdict"] == "not reproduced" and got["simulated"].startswith(
        "significant: RDLPFC")
    only = _claim(kind="none_significant", roi="RDLPFC", lower=None, higher=None,
                  pairs=[("egocentric", "haptic")])
    assert cmp.evaluate_claim(only, _tests(*rows), EMPTY)["verdict"] == "reproduced"


@pytest.mark.parametrize(("shift", "p", "verdict"), [
    (5.0, 0.001, "reproduced"), (5.0, 0.3, "direction only"), (-5.0, 0.001, "not reproduced"),
])
def test_delay_effect_verdicts(shift, p, verdict):
    measures = pd.DataFrame([
        {"participant": f"sub-0{i}", "modality": m, "delay": d, "measure": "completion_time_s",
         "roi": "", "value": 100.0 + i + (shift if d == 1.0 else 0.0)}
        for i in (1, 2) for m in MODALITIES for d in (0.0, 1.0)])
    tests = _tests({"measure": "completion_time_s", "roi": "", "delay": np.nan,
                    "test": "rm_anova:delay", "p": p})
    claim = cmp.Claim(id="X", section="V-A", measure="completion_time_s", kind="delay_effect",
                      direction="increase", text="t")
    assert cmp.evaluate_claim(claim, tests, measures)["verdict"] == verdict


def test_claims_of_the_quick_study():
    """On the committed quick study, the verdicts follow from its tests.csv by the rules."""
    paper = cmp.load_paper(PAPER_TOML)
    measures, tests = cmp.load_results(EXPECTED)
    v = cmp.evaluate_claims(paper, tests, measures).set_index("id")
    t = pd.read_csv(EXPECTED / "tests.csv")
    apfc = t[(t["measure"] == "hbo_beta") & (t["roi"] == "APFC") & (t["delay"] == 0.5)]
    pair = apfc[(apfc["a"] == "egocentric") & (apfc["b"] == "exocentric")].iloc[0]
    sign = pair["rank_diff"] if "rank_diff" in pair.index else pair["estimate"]
    expect = ("not reproduced" if sign >= 0 else
              "reproduced" if pair["p_adj"] < 0.05 else "direction only")
    assert v.loc["C4", "verdict"] == expect
    fried = apfc[apfc["test"] == "friedman"].iloc[0]
    assert v.loc["C3", "verdict"] == ("reproduced" if fried["p"] < 0.05 else "not reproduced")
    assert set(v["verdict"]) <= {"reproduced", "size differs", "direction only",
                                 "not reproduced"}


# ---------------------------------------------------------------- command line
def test_cli_writes_markdown_atomically(tmp_path, capsys):
    out = tmp_path / "cmp.md"
    assert _main([str(EXPECTED), "--paper", str(PAPER_TOML), "--out", str(out), "-q"]) == 0
    assert out.read_text(encoding="utf-8") == cmp.compare(EXPECTED, PAPER_TOML)
    assert capsys.readouterr().out == ""
    assert [p.name for p in tmp_path.iterdir()] == ["cmp.md"]


def test_cli_errors_are_one_line(tmp_path, capsys):
    assert _main([str(tmp_path / "missing"), "--paper", str(PAPER_TOML), "-q"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "results folder not found" in err
    assert _main([str(tmp_path), "--paper", str(PAPER_TOML), "-q"]) == 2
    assert "no measures.csv and tests.csv" in capsys.readouterr().err
    bad = tmp_path / "paper.toml"
    bad.write_text(PAPER_TOML.read_text(encoding="utf-8") + "\n[extra]\nx = 1\n",
                   encoding="utf-8")
    out = tmp_path / "cmp.md"
    assert _main([str(EXPECTED), "--paper", str(bad), "--out", str(out), "-q"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "extra" in err
    assert not out.exists()


# ---------------------------------------------------------------- direction, size, class
def test_direction_from_signed_ranks_not_estimate():
    # zero-inflated outcome: the estimate (median-like) is 0 but W+ − W− says Ego < Exo
    tests = _tests({"a": "egocentric", "b": "exocentric", "estimate": 0.0, "rank_diff": -21.0,
                    "p": 0.01, "p_adj": 0.02})
    assert cmp.evaluate_claim(_claim(), tests, EMPTY)["verdict"] == "reproduced"
    tests = _tests({"a": "egocentric", "b": "exocentric", "estimate": -1.0, "rank_diff": 21.0,
                    "p": 0.01, "p_adj": 0.02})
    assert cmp.evaluate_claim(_claim(), tests, EMPTY)["verdict"] == "not reproduced"


@pytest.mark.parametrize(("paper_r", "verdict"), [
    (0.54, "reproduced"), (0.20, "size differs"), (None, "reproduced"),
])
def test_pair_size_against_simulated_interval(paper_r, verdict):
    tests = _tests({"a": "egocentric", "b": "exocentric", "estimate": -1.0, "rank_diff": -50.0,
                    "p": 0.01, "p_adj": 0.02, "effect_size": 0.6, "ci_low": 0.4,
                    "ci_high": 0.8})
    got = cmp.evaluate_claim(_claim(r=paper_r), tests, EMPTY)
    assert got["verdict"] == verdict
    if paper_r is not None:
        assert ("inside" in got["simulated"]) == (verdict == "reproduced")


def test_omnibus_size_against_simulated_interval():
    tests = _tests({"test": "friedman", "statistic": 8.0, "p": 0.01, "effect_size": 0.3,
                    "df1": 2, "ci_low": 0.2, "ci_high": 0.5})
    ok = _claim(kind="omnibus", lower=None, higher=None, effect_size=0.25)
    off = _claim(kind="omnibus", lower=None, higher=None, effect_size=0.05)
    assert cmp.evaluate_claim(ok, tests, EMPTY)["verdict"] == "reproduced"
    assert cmp.evaluate_claim(off, tests, EMPTY)["verdict"] == "size differs"


def test_claim_classes(paper):
    classes = {c.id: c.claim_class for c in paper.claims}
    assert classes["C5"] == "implied" and classes["A13"] == "derived"
    assert classes["A5"] == "stated"
    assert _claim(basis="derived").claim_class == "derived"


def test_paper_inconsistencies_found_from_the_numbers(paper):
    found = cmp.paper_inconsistencies(paper)
    assert any("average_speed_m_s: every 0.5 s cell repeats the 0.2 s cell" in x for x in found)
    # n = χ²/(W (k − 1)) = 8.54 / (0.164 · 2) = 26.0
    assert any("C3" in x and "n = 26.0" in x for x in found)
    assert any("collision rate is headed '%'" in x for x in found)


# ---------------------------------------------------------------- stability
def test_bootstrap_tests_equal_run_tests(paper):
    measures, _ = cmp.load_results(EXPECTED)
    mine = cmp.claim_tests(measures, paper)
    ref = run_tests(measures)
    keys = ["measure", "roi", "delay", "test", "a", "b"]
    merged = mine.merge(ref, on=keys, suffixes=("", "_ref"))
    assert len(merged) == len(mine) > 20
    for col in ("statistic", "p", "effect_size"):
        np.testing.assert_allclose(merged[col], merged[f"{col}_ref"], rtol=1e-10, equal_nan=True)
    pairs = merged[merged.test == "wilcoxon"]
    np.testing.assert_allclose(pairs.p_adj, pairs.p_adj_ref, rtol=1e-10, equal_nan=True)
    np.testing.assert_allclose(pairs.rank_diff, pairs.rank_diff_ref, equal_nan=True)


def test_bootstrap_stability_seeded_and_bounded(paper):
    measures, tests = cmp.load_results(EXPECTED)
    obs = cmp.evaluate_claims(paper, tests, measures)
    a = cmp.bootstrap_stability(paper, measures, obs, n_boot=4, seed=1)
    assert a.equals(cmp.bootstrap_stability(paper, measures, obs, n_boot=4, seed=1))
    assert list(a.id) == [c.id for c in paper.claims]
    assert a.same_verdict.between(0, 1).all() and a.reproduced_share.between(0, 1).all()
    # a clear delay effect keeps its verdict in every replicate
    assert a.set_index("id").loc["A13", "same_verdict"] == 1.0


def test_seed_stability_table():
    v1 = pd.DataFrame({"id": ["X", "Y"], "verdict": ["reproduced", "not reproduced"]})
    v2 = pd.DataFrame({"id": ["X", "Y"], "verdict": ["reproduced", "reproduced"]})
    out = cmp.seed_stability({"s1": v1, "s2": v2})
    assert out.reproduced_share.tolist() == [1.0, 0.5]
    assert out.s2.tolist() == ["reproduced", "reproduced"]


def test_cli_several_folders_and_calibrated(tmp_path):
    out = tmp_path / "cmp.md"
    assert _main([str(EXPECTED), str(EXPECTED), "--paper", str(PAPER_TOML), "--calibrated",
                  "hbo_beta", "--out", str(out), "-q"]) == 0
    text = out.read_text(encoding="utf-8")
    assert "### Across study seeds" in text and "- calibrated, stated:" in text
    assert "Calibrated measures" in text and "hbo_beta" in text
