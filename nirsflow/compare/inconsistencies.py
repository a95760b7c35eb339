"""Checks of a paper's own numbers: what does not add up, found from the paper-values file.

Listed beside the comparison so that a claim is not judged against a value
the paper itself contradicts:

- Table I cells repeated exactly across delays (e.g. a copy error);
- the number of participants a Friedman test implies, n = χ² / (W (k − 1))
  (Kendall's W = χ² / (n (k − 1))), where it differs from the stated N;
- a collision "rate (%)" whose printed values are all below 1, which reads
  like fractions of time rather than percent;
- the transcriber's own notes (``[notes]`` of the file).
"""

from __future__ import annotations

import numpy as np

from ._format import TABLE1_MEASURES
from .paper import PaperValues

__all__ = ["paper_inconsistencies"]


def paper_inconsistencies(paper: PaperValues) -> list[str]:
    """One line per inconsistency found in ``paper`` (automatic checks, then the notes)."""
    out = []
    cells = paper.table1.cells
    for measure in TABLE1_MEASURES:
        by_mod = {}
        for c in cells:
            by_mod.setdefault(c.modality, []).append((c.delay, getattr(c, measure)))
        delays = sorted({c.delay for c in cells})
        for d1, d2 in zip(delays, delays[1:]):
            same = [m for m, vals in by_mod.items()
                    if (v1 := dict(vals).get(d1)) is not None and (v2 := dict(vals).get(d2))
                    is not None and v1.mean == v2.mean and v1.sd == v2.sd]
            if len(same) == len(by_mod) and same:
                out.append(f"Table I {measure}: every {d2:g} s cell repeats the {d1:g} s cell "
                           "exactly (mean and SD)")
    for c in paper.claims:
        if c.kind == "omnibus" and c.statistic is not None and c.effect_size:
            k = (c.df if c.df is not None else 2) + 1
            n = c.statistic / (c.effect_size * (k - 1))
            if not np.isclose(n, paper.source.participants, atol=0.5):
                out.append(f"claim {c.id}: χ² = {c.statistic:g} with W = {c.effect_size:g} "
                           f"implies n = {n:.1f} participants, not the stated "
                           f"{paper.source.participants}")
    coll = [c.collision_rate_pct.mean for c in cells]
    if coll and max(coll) < 1.0:
        out.append(f"Table I collision rate is headed '%' but every value is below 1 "
                   f"(max {max(coll):g}): fractions of time, or percent?")
    out += [f"note {key}: {text}" for key, text in paper.notes.items()]
    return out
