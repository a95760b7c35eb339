"""CI reproduction of the study statistics (issue 6, point 5).

Simulates the quick study (``studies/quick/study.toml``: the paper's 3 × 4
design on the small facility) with the console scripts a user runs,

    run-study studies/quick/study.toml --out STUDY --workers 2 --participants 4
    analyse-study STUDY --out RESULTS --workers 2

and compares ``tables/tests.csv`` and ``tables/measures.csv`` with the values
committed in ``studies/quick/expected/``: same columns, same rows (same keys,
same order), the same empty (NaN) cells, the same text, and every number
within ``|actual - expected| <= ATOL_REL * scale + RTOL * |expected|``, where
``scale`` is the largest ``|expected|`` of that column among the rows of the
same measure (so that near-zero values of a measure whose values are ~1e-7
mol/L, the HbO betas, are not held to an absolute 1e-9). The CSVs carry 10
significant digits, so RTOL = 1e-6 is far above their rounding and far below
any real change. Any difference fails, printing the first differing rows.

This is a regression check by design: the expected values are the code's own
output, accepted on purpose with ``scripts/update_expected_study.py``
(``studies/quick/README.md``). The correctness of the numbers is tested
elsewhere against independent references; the sanity tests below check what
holds whatever the captured values (cells present, p in [0, 1], the test
layout), and ``test_comparison_*`` check that the comparison can fail.

About 6-10 min on the shared 2-core machine (``studies/quick/README.md``).
"""

from __future__ import annotations

import fcntl
import itertools
import json
import math
import os
import shutil
import subprocess
import sys
import tomllib
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from nirsflow.subjective import TLX_MEASURES

# one xdist group: with `pytest -n 2 --dist loadgroup` the study runs on one worker only
pytestmark = [pytest.mark.study, pytest.mark.timeout(1500), pytest.mark.xdist_group("study")]

ROOT = Path(__file__).resolve().parents[1]
STUDY_TOML = ROOT / "studies" / "quick" / "study.toml"
EXPECTED = ROOT / "studies" / "quick" / "expected"
PARTICIPANTS = 4  # keep equal to scripts/update_expected_study.py (checked below)
WORKERS = 2
RTOL = 1e-6
ATOL_REL = 1e-9
SHOW = 10  # differing rows printed

KEYS = {
    "measures.csv": ["participant", "modality", "delay", "measure", "roi"],
    "tests.csv": ["measure", "roi", "delay", "test", "a", "b"],
}
MODALITIES = ("egocentric", "haptic", "exocentric")
BEHAVIOUR = ("completion_time_s", "average_speed_m_s", "collision_rate_pct", "rmse_m")
FNIRS = ("hbo_beta", "hbr_beta")
PAIRS = [("egocentric", "haptic"), ("egocentric", "exocentric"), ("haptic", "exocentric")]


# --------------------------------------------------------------------------- comparison


def read_table(path: Path) -> pd.DataFrame:
    """A results CSV as text: every cell a string, empty cells ``""``."""
    return pd.read_csv(path, dtype=str, keep_default_na=False)


def _numeric(col: pd.Series) -> pd.Series | None:
    """The column as floats (``""`` → NaN), or None if a non-empty cell is not a number."""
    values = pd.to_numeric(col.where(col != "", None), errors="coerce")
    if (values.isna() & (col != "")).any():
        return None
    return values.astype(float)


def _key(row: pd.Series, keys: list[str]) -> str:
    return " ".join(f"{k}={row[k]!s}" for k in keys)


def compare_tables(actual: pd.DataFrame, expected: pd.DataFrame, keys: list[str], *,
                   name: str = "table", rtol: float = RTOL,
                   atol_rel: float = ATOL_REL) -> str | None:
    """Compare two results tables read with :func:`read_table`.

    Returns None when they agree, else a readable report of the differences
    (the first :data:`SHOW` differing rows, cell by cell).
    """
    head = f"{name} differs from studies/quick/expected/{name}"
    if list(actual.columns) != list(expected.columns):
        return (f"{head}: columns\n  expected {list(expected.columns)}\n"
                f"  actual   {list(actual.columns)}")
    a_keys = actual[keys].apply(_key, axis=1, keys=keys)
    e_keys = expected[keys].apply(_key, axis=1, keys=keys)
    for label, k in (("actual", a_keys), ("expected", e_keys)):
        dup = k[k.duplicated()]
        if len(dup):
            return f"{head}: duplicate keys in {label}: {list(dup[:SHOW])}"
    missing = sorted(set(e_keys) - set(a_keys))
    extra = sorted(set(a_keys) - set(e_keys))
    if missing or extra:
        lines = [f"{head}: rows {len(actual)} (expected {len(expected)}); "
                 f"{len(missing)} missing, {len(extra)} extra"]
        lines += [f"  missing  {k}" for k in missing[:SHOW]]
        lines += [f"  extra    {k}" for k in extra[:SHOW]]
        return "\n".join(lines)
    if list(a_keys) != list(e_keys):
        first = next(i for i, (x, y) in enumerate(zip(a_keys, e_keys, strict=True)) if x != y)
        return (f"{head}: same rows in another order; first at line {first + 2}:\n"
                f"  expected {e_keys.iloc[first]}\n  actual   {a_keys.iloc[first]}")

    group = expected["measure"] if "measure" in expected.columns else pd.Series("", expected.index)
    bad: dict[int, list[str]] = {}
    for col in (c for c in expected.columns if c not in keys):
        e_num, a_num = _numeric(expected[col]), _numeric(actual[col])
        if e_num is None or a_num is None:  # text column: exact
            for i in np.flatnonzero((actual[col] != expected[col]).to_numpy()):
                bad.setdefault(i, []).append(
                    f"{col}: expected {expected[col].iat[i]!r}, got {actual[col].iat[i]!r}")
            continue
        scale = e_num.abs().groupby(group).transform("max").fillna(0.0)
        e, a = e_num.to_numpy(), a_num.to_numpy()
        nan_e, nan_a = np.isnan(e), np.isnan(a)
        with np.errstate(invalid="ignore"):
            close = np.abs(a - e) <= atol_rel * scale.to_numpy() + rtol * np.abs(e)
        ok = (nan_e & nan_a) | (~nan_e & ~nan_a & close)
        for i in np.flatnonzero(~ok):
            diff = abs(a[i] - e[i])
            rel = diff / abs(e[i]) if e[i] != 0 else math.inf
            bad.setdefault(i, []).append(
                f"{col}: expected {expected[col].iat[i] or 'NaN'}, got "
                f"{actual[col].iat[i] or 'NaN'} (abs {diff:.3g}, rel {rel:.3g})")
    if not bad:
        return None
    lines = [f"{head}: {len(bad)} of {len(expected)} rows (rtol {rtol:g}, "
             f"atol {atol_rel:g} × column scale per measure); first {min(SHOW, len(bad))}:"]
    for i in sorted(bad)[:SHOW]:
        lines.append(f"  line {i + 2}: {e_keys.iat[i]}")
        lines += [f"      {d}" for d in bad[i]]
    lines.append("an intended change? regenerate with "
                 ".venv/bin/python scripts/update_expected_study.py")
    return "\n".join(lines)


# --------------------------------------------------------------------------- the run


def _command(name: str) -> list[str]:
    """The installed console script beside this Python, else ``python -m cli.<module>``."""
    script = Path(sys.executable).parent / name
    if script.is_file():
        return [str(script)]
    return [sys.executable, "-m", f"cli.{name.replace('-', '_')}"]


def _run(cmd: list[str]) -> str:
    proc = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True)
    assert proc.returncode == 0, (
        f"{' '.join(cmd)} exited {proc.returncode}\n{proc.stderr[-4000:]}")
    return proc.stdout


@pytest.fixture(scope="module")
def quick(tmp_path_factory) -> dict:
    """Simulate and analyse the reduced quick study once per test session.

    Under pytest-xdist, every worker that runs a test of this module would build
    the module fixture: the first one simulates, in the folder the workers
    share, under a file lock, and the others wait and reuse it (the pattern of
    pytest-xdist's docs, "Making session-scoped fixtures execute only once").
    """
    shared = tmp_path_factory.getbasetemp()
    if os.environ.get("PYTEST_XDIST_WORKER"):
        shared = shared.parent
    base = shared / "quick-study"
    done, failed = base / "done.json", shared / "quick-study.failed"
    with open(shared / "quick-study.lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        if failed.is_file():  # another worker tried already: fail the same way, at once
            pytest.fail(failed.read_text(), pytrace=False)
        if not done.is_file():
            shutil.rmtree(base, ignore_errors=True)
            study, results = base / "study", base / "results"
            try:
                sim_out = _run(_command("run-study") + [
                    str(STUDY_TOML), "--out", str(study), "--workers", str(WORKERS),
                    "--participants", str(PARTICIPANTS), "-q"])
                ana_out = _run(_command("analyse-study") + [
                    str(study), "--out", str(results), "--workers", str(WORKERS), "-q"])
            except AssertionError as err:
                failed.write_text(str(err))
                raise
            done.write_text(json.dumps({"study": str(study), "results": str(results),
                                        "sim_stdout": sim_out, "analyse_stdout": ana_out}))
    run = json.loads(done.read_text())
    return run | {"study": Path(run["study"]), "results": Path(run["results"])}


@pytest.fixture(scope="module")
def measures(quick) -> pd.DataFrame:
    return pd.read_csv(quick["results"] / "tables" / "measures.csv", keep_default_na=False,
                       na_values=[""]).fillna({"roi": ""})


@pytest.fixture(scope="module")
def tests_table(quick) -> pd.DataFrame:
    return pd.read_csv(quick["results"] / "tables" / "tests.csv", keep_default_na=False,
                       na_values=[""]).fillna({"roi": "", "a": "", "b": ""})


# --------------------------------------------------------------------------- drift


def test_expected_values_are_for_this_design():
    prov = json.loads((EXPECTED / "provenance.json").read_text())
    assert prov["participants"] == PARTICIPANTS
    assert prov["study"] == "studies/quick/study.toml"


@pytest.mark.parametrize("name", ["tests.csv", "measures.csv"])
def test_statistics_match_expected(quick, name):
    actual = read_table(quick["results"] / "tables" / name)
    expected = read_table(EXPECTED / name)
    report = compare_tables(actual, expected, KEYS[name], name=name)
    if report is not None:
        pytest.fail(report, pytrace=False)


# --------------------------------------------------------------------------- sanity


def test_commands_say_where_results_went(quick):
    assert quick["sim_stdout"].strip().splitlines()[-1] == (
        f"{PARTICIPANTS} participants in {quick['study']}")
    assert str(quick["results"]) in quick["analyse_stdout"].strip().splitlines()[-1]
    res = quick["results"]
    for rel in ("report.html", "config.json", "tables/table1_behaviour.csv",
                "tables/table2_hbo.csv", "tables/trials.csv", "figures/fig4_rmse.png",
                "figures/fig5_heatmap.png", "figures/fig6_boxplots.png"):
        assert (res / rel).is_file(), rel


def _cells(design: dict) -> set[tuple[str, str, float]]:
    subs = [f"sub-{i:02d}" for i in range(1, PARTICIPANTS + 1)]
    return set(itertools.product(subs, design["modalities"], design["delays_s"]))


def test_every_cell_of_every_measure_is_present(quick, measures):
    """Every cell, except completion time and speed where no trial reached its target."""
    design = tomllib.loads(STUDY_TOML.read_text())["study"]
    rois = sorted(tomllib.loads((quick["study"] / "rois.toml").read_text())["rois"])
    assert set(design["modalities"]) == set(MODALITIES)
    cells = _cells(design)
    trials = pd.read_csv(quick["results"] / "tables" / "trials.csv")
    assert set(zip(trials.participant, trials.modality, trials.delay, strict=True)) == cells
    done = trials.groupby(["participant", "modality", "delay"]).complete.any()
    reached = {k for k, v in done.items() if v}
    assert len(reached) >= len(cells) // 2  # most trials reach the target
    got = {(m, r): set(zip(g.participant, g.modality, g.delay, strict=True))
           for (m, r), g in measures.groupby(["measure", "roi"])}
    want = ({(m, ""): cells for m in ("collision_rate_pct", "rmse_m")}
            | {(m, ""): reached for m in ("completion_time_s", "average_speed_m_s")}
            | {(m, ""): cells for m in TLX_MEASURES}  # one NASA-TLX rating per trial
            | {(m, r): cells for m in FNIRS for r in rois})
    assert set(got) == set(want)
    for k, v in want.items():
        assert got[k] == v, (k, sorted(v ^ got[k])[:5])
    assert len(measures) == sum(len(v) for v in want.values())  # one value per cell


def test_measures_are_plausible(measures):
    timeout = tomllib.loads(STUDY_TOML.read_text())["trial"]["timeout_s"]
    assert np.isfinite(measures.value).all()
    v = {m: g.value.to_numpy() for m, g in measures.groupby("measure")}
    assert ((v["collision_rate_pct"] >= 0) & (v["collision_rate_pct"] <= 100)).all()
    assert (v["rmse_m"] > 0).all()
    assert ((v["completion_time_s"] > 0) & (v["completion_time_s"] <= timeout)).all()
    assert (v["average_speed_m_s"] > 0).all()
    assert (v["hbo_beta"] != 0).any() and (v["hbr_beta"] != 0).any()


def test_p_values_are_probabilities(tests_table):
    for col in ("p", "p_adj"):
        p = tests_table[col].dropna()
        assert ((p >= 0) & (p <= 1)).all(), col
    both = tests_table.dropna(subset=["p", "p_adj"])
    assert len(both) > 0
    assert (both.p_adj >= both.p - 1e-12).all()  # BH never lowers a p
    assert tests_table.loc[tests_table.p_adj.notna(), "test"].isin(
        ["wilcoxon", "paired_t"]).all()
    assert (tests_table.n.dropna() <= PARTICIPANTS).all()


def test_layout_of_tests_per_measure_roi_and_delay(measures, tests_table):
    design = tomllib.loads(STUDY_TOML.read_text())["study"]
    outcomes = set(measures.groupby(["measure", "roi"]).groups)
    t = tests_table
    assert set(t.groupby(["measure", "roi"]).groups) == outcomes
    for (m, r), g in t.groupby(["measure", "roi"]):
        anova = g[g.delay.isna()]
        assert sorted(anova.test) == ["rm_anova:delay", "rm_anova:modality",
                                      "rm_anova:modality*delay"], (m, r)
        assert sorted(g.delay.dropna().unique()) == sorted(design["delays_s"]), (m, r)
        for d, gd in g.dropna(subset=["delay"]).groupby("delay"):
            where = (m, r, d)
            assert (gd.test == "friedman").sum() == 1, where  # the paper's nonparametric path
            sw = gd[gd.test == "shapiro"]  # normality of the paired differences a − b
            assert list(zip(sw.a, sw.b, strict=True)) == PAIRS, where
            pairs = list(zip(gd.loc[gd.test == "wilcoxon", "a"],
                             gd.loc[gd.test == "wilcoxon", "b"], strict=True))
            assert pairs == PAIRS, where
            assert len(gd) == 1 + 3 + 3, where


# ------------------------------------------------------------------ the comparison can fail


def _toy() -> pd.DataFrame:
    return pd.DataFrame({"measure": ["hbo_beta", "hbo_beta", "rmse_m"],
                         "roi": ["APFC", "RDLPFC", ""], "delay": ["0.5", "0.5", "0.5"],
                         "value": ["1.234567891e-07", "3.0e-17", "0.3141592654"],
                         "label": ["large", "small", ""]})


TOY_KEYS = ["measure", "roi", "delay"]


def test_comparison_accepts_equal_and_rounding_noise():
    e = _toy()
    assert compare_tables(e.copy(), e, TOY_KEYS) is None
    a = e.copy()
    a.loc[0, "value"] = "1.234567892e-07"  # 1e-9 relative
    a.loc[1, "value"] = "-2.0e-17"         # float noise near zero, far below the measure's scale
    assert compare_tables(a, e, TOY_KEYS) is None


@pytest.mark.parametrize("change, needle", [
    ((0, "value", "1.2346e-07"), "value: expected 1.234567891e-07"),
    ((2, "value", ""), "got NaN"),
    ((2, "label", "tiny"), "label: expected ''"),
    ((1, "roi", "LDLPFC"), "missing"),
])
def test_comparison_reports_drift(change, needle):
    e = _toy()
    a = e.copy()
    i, col, val = change
    a.loc[i, col] = val
    report = compare_tables(a, e, TOY_KEYS, name="toy.csv")
    assert report is not None and needle in report, report


def test_comparison_reports_reordering_and_new_columns():
    e = _toy()
    assert "another order" in compare_tables(e.iloc[::-1].reset_index(drop=True), e, TOY_KEYS)
    assert "columns" in compare_tables(e.assign(extra="1"), e, TOY_KEYS)
