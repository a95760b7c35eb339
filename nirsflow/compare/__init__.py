"""Set an analysed study beside a paper's published results, claim by claim.

- :mod:`.paper` — the paper-values TOML (cells, claims and their class)
- :mod:`.results` — an ``analyse-study`` results folder
- :mod:`.verdicts` — verdict rules: direction, significance, size
- :mod:`.stability` — participant bootstrap and across-seed stability
- :mod:`.inconsistencies` — what does not add up in the paper's own numbers
- :mod:`.render` — the markdown and :func:`compare`

Command: ``nirsflow compare RESULTS [RESULTS ...] --paper PAPER.toml --out comparison.md``.
"""

from .inconsistencies import paper_inconsistencies
from .paper import Claim, PaperValues, load_paper
from .render import compare, fnirs_tables, render_markdown
from .results import find_results, load_results
from .stability import bootstrap_stability, claim_tests, seed_stability
from .verdicts import (
    DIRECTION_ONLY,
    NOT_REPRODUCED,
    NOT_TESTED,
    REPRODUCED,
    SIZE_DIFFERS,
    VERDICTS,
    cell_comparison,
    evaluate_claim,
    evaluate_claims,
    rmse_comparison,
    table1_comparison,
)

__all__ = [
    "DIRECTION_ONLY",
    "NOT_REPRODUCED",
    "NOT_TESTED",
    "REPRODUCED",
    "SIZE_DIFFERS",
    "VERDICTS",
    "Claim",
    "PaperValues",
    "bootstrap_stability",
    "cell_comparison",
    "claim_tests",
    "compare",
    "evaluate_claim",
    "evaluate_claims",
    "find_results",
    "fnirs_tables",
    "load_paper",
    "load_results",
    "paper_inconsistencies",
    "render_markdown",
    "rmse_comparison",
    "seed_stability",
    "table1_comparison",
]
