"""An analysed study's results: ``measures.csv`` and ``tests.csv`` of ``analyse-study``."""

from __future__ import annotations

from pathlib import Path

import pandas as pd

from ..errors import UserError
from ..stats import check_measures

__all__ = ["TESTS_NEEDED", "find_results", "load_results"]

TESTS_NEEDED = ("measure", "roi", "delay", "test", "a", "b", "statistic", "p", "p_adj",
                "effect_size", "n", "df1", "df2", "estimate")


def find_results(results_dir: str | Path) -> tuple[Path, Path]:
    """``(measures.csv, tests.csv)`` in ``RESULTS_DIR/tables/`` or ``RESULTS_DIR/``."""
    d = Path(results_dir)
    if not d.is_dir():
        raise UserError("results folder not found", path=d,
                        hint="give the --out folder of analyse-study")
    for base in (d / "tables", d):
        m, t = base / "measures.csv", base / "tests.csv"
        if m.is_file() and t.is_file():
            return m, t
    raise UserError("no measures.csv and tests.csv in this folder or its tables/", path=d,
                    hint="run analyse-study STUDY --out RESULTS_DIR first")


def _read_csv(path: Path) -> pd.DataFrame:
    try:
        return pd.read_csv(path, dtype={"participant": str, "roi": str, "a": str, "b": str,
                                        "test": str, "measure": str})
    except (pd.errors.ParserError, pd.errors.EmptyDataError, UnicodeDecodeError) as err:
        raise UserError(f"not a readable CSV ({err})", path=path) from None


def load_results(results_dir: str | Path) -> tuple[pd.DataFrame, pd.DataFrame]:
    """The measures and tests tables of an analysed study, checked and typed."""
    mpath, tpath = find_results(results_dir)
    try:
        measures = check_measures(_read_csv(mpath))
    except UserError as err:
        raise UserError(err.message, path=mpath, hint=err.hint) from None
    tests = _read_csv(tpath)
    missing = [c for c in TESTS_NEEDED if c not in tests.columns]
    if missing:
        raise UserError(f"tests table lacks column(s) {', '.join(missing)}", path=tpath,
                        hint="use the tests.csv written by analyse-study")
    for col in ("roi", "a", "b"):
        tests[col] = tests[col].fillna("").astype(str)
    return measures, tests

