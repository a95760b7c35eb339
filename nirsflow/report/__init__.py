"""The paper's tables, figures and the HTML report (paper V).

Public names are re-exported lazily, so that importing ``nirsflow.report``
stays cheap (the statistics and matplotlib load on first use):

- :mod:`nirsflow.report.tables` — ``write_tables`` (Table I, RMSE, Table II,
  ``measures.csv``, ``tests.csv``)
- :mod:`nirsflow.report.figures` — ``write_figures`` (Fig. 4, 5, 6)
"""

from __future__ import annotations

import importlib

_LAZY = {
    "write_tables": "tables",
    "write_figures": "figures",
}


def __getattr__(name: str):
    if name in _LAZY:
        return getattr(importlib.import_module(f".{_LAZY[name]}", __name__), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


__all__ = [*_LAZY]
