"""The within-subject design of a study: its factors and their levels.

The paper's design (IV-A) is 3 modalities × 4 delays, every participant in
every cell; it is the default. A lab with another design names its factors in
the analysis config (or in ``STUDY/study.toml``)::

    [design]
    factors = [
        { name = "display", levels = ["monitor", "headset"] },
        { name = "load", levels = [1, 2, 3], unit = "items" },
    ]

One or two factors. Levels are all numbers (read as floats, printed with
``unit``) or all names. With two factors, the **first** is the one compared
pairwise (post hoc) at each level of the **second** (the paper compares the
modalities at each delay); the repeated-measures ANOVA spans both.

The events' ``trial_type`` names a cell by its levels in factor order, joined
by ``/`` (``exocentric/0.5``, ``headset/2``; one factor: ``headset``). Numeric
levels match by value (``0.50`` is ``0.5``). ``baseline`` and ``rest`` rows are
session phases, not cells.

Each factor becomes a column of ``measures.csv`` (named after it) and, for the
second factor, of ``tests.csv``.
"""

from __future__ import annotations

import math
import re
from typing import Annotated

from pydantic import Field, field_validator, model_validator

from ..vocabulary import MODALITIES
from ._base import StrictModel

__all__ = ["DesignConfig", "Factor", "PAPER_DESIGN", "RESERVED_NAMES"]

#: Column names of the tidy tables that a factor may not take.
RESERVED_NAMES = frozenset({
    "participant", "measure", "roi", "value", "test", "a", "b", "statistic", "p", "p_adj",
    "effect_size", "n", "df1", "df2", "eps", "estimate", "label", "choice", "run", "onset",
    "duration", "trial_type", "truncated", "complete", "condition",
})
_NAME = re.compile(r"^[a-z][a-z0-9_]*$")


class Factor(StrictModel):
    """One within-subject factor.

    Attributes
    ----------
    name : str
        Lower-case identifier (``modality``, ``load``); the column it becomes.
    levels : list of float or list of str
        At least two, distinct, in the order tables and figures use.
    unit : str, default=""
        Unit of numeric levels (``"s"`` prints ``0.5 s``).
    """

    name: str
    levels: Annotated[tuple[str, ...] | tuple[float, ...], Field(union_mode="left_to_right")]
    unit: str = ""

    @field_validator("name")
    @classmethod
    def _identifier(cls, v: str) -> str:
        if not _NAME.match(v):
            raise ValueError(f"factor name {v!r} must be a lower-case identifier (a-z, 0-9, _)")
        if v in RESERVED_NAMES:
            raise ValueError(f"factor name {v!r} is a column of the tidy tables; choose another")
        return v

    @field_validator("levels")
    @classmethod
    def _distinct(cls, v: tuple) -> tuple:
        if len(v) < 2:
            raise ValueError(f"a factor needs at least two levels, got {list(v)}")
        if isinstance(v[0], str):
            bad = [x for x in v if "/" in x or not x.strip() or x.strip().lower() in
                   ("baseline", "rest") or x != x.strip()]
            if bad:
                raise ValueError(f"level(s) {bad} may not be empty, hold '/' or spaces at "
                                 "either end, or be baseline/rest")
        elif not all(math.isfinite(x) for x in v):
            raise ValueError("numeric levels must be finite")
        if len(set(v)) != len(v):
            raise ValueError(f"levels must be distinct, got {list(v)}")
        return v

    @property
    def numeric(self) -> bool:
        """Whether the levels are numbers."""
        return not isinstance(self.levels[0], str)

    def parse(self, text: str) -> float | str:
        """The level named by ``text``; ValueError when it is not one of :attr:`levels`."""
        text = text.strip()
        if self.numeric:
            try:
                x = float(text)
            except ValueError:
                raise ValueError(f"{self.name} {text!r} is not a number") from None
            for lv in self.levels:
                if math.isclose(x, lv, rel_tol=0.0, abs_tol=1e-9):
                    return lv
        elif text in self.levels:
            return text
        raise ValueError(f"{self.name} {text!r} is not a level "
                         f"({', '.join(self.fmt(lv) for lv in self.levels)})")

    def rank(self, level) -> int:
        """Position of ``level`` in :attr:`levels` (unknown levels last)."""
        for i, lv in enumerate(self.levels):
            if lv == level:
                return i
        return len(self.levels)

    def fmt(self, level) -> str:
        """A level as printed: ``0.5 s`` / ``1.0 s`` for the paper's delays, ``Headset`` for names."""
        if not self.numeric:
            return str(level)
        x = float(level)
        text = f"{x:.1f}" if round(x, 1) == x else f"{x:g}"
        return f"{text} {self.unit}" if self.unit else text

    def title(self, level) -> str:
        """A level as a table cell or figure label: numbers as :meth:`fmt`, names capitalised."""
        return self.fmt(level) if self.numeric else str(level).capitalize()

    def token(self, level) -> str:
        """A level as written in ``trial_type`` (``0.5``, ``haptic``)."""
        return f"{float(level):g}" if self.numeric else str(level)


class DesignConfig(StrictModel):
    """The study's within-subject factors (one or two); the paper's 3 × 4 by default.

    Attributes
    ----------
    factors : list of Factor, default=modality (egocentric, haptic, exocentric) × delay (0, 0.2, 0.5, 1.0 s)
        The first factor is compared pairwise at each level of the second.
    """

    factors: tuple[Factor, ...] = Field(
        default=(
            Factor(name="modality", levels=MODALITIES),
            Factor(name="delay", levels=(0.0, 0.2, 0.5, 1.0), unit="s"),
        ),
        min_length=1, max_length=2,
    )

    @model_validator(mode="after")
    def _distinct_names(self) -> DesignConfig:
        names = [f.name for f in self.factors]
        if len(set(names)) != len(names):
            raise ValueError(f"factor names must be distinct, got {names}")
        return self

    @property
    def names(self) -> list[str]:
        """The factor names, in order (the cell columns of ``measures.csv``)."""
        return [f.name for f in self.factors]

    @property
    def compared(self) -> Factor:
        """The factor whose levels are compared pairwise (the first)."""
        return self.factors[0]

    @property
    def by(self) -> Factor | None:
        """The factor at each of whose levels the comparison is made (the second), if any."""
        return self.factors[1] if len(self.factors) > 1 else None

    def factor(self, name: str) -> Factor:
        """The factor called ``name``."""
        for f in self.factors:
            if f.name == name:
                return f
        raise KeyError(name)

    def parse(self, trial_type: str) -> tuple:
        """``"exocentric/0.5"`` → ``("exocentric", 0.5)``: one level per factor.

        Raises
        ------
        ValueError
            Wrong number of parts or a part that is not a level of its factor.
        """
        parts = str(trial_type).strip().split("/")
        if len(parts) != len(self.factors):
            raise ValueError(f"unknown condition {trial_type!r} (expected {self.grammar})")
        try:
            return tuple(f.parse(p) for f, p in zip(self.factors, parts))
        except ValueError as err:
            raise ValueError(f"unknown condition {trial_type!r} ({err})") from None

    def trial_type(self, cell) -> str:
        """The canonical ``trial_type`` of a cell (levels in factor order)."""
        return "/".join(f.token(v) for f, v in zip(self.factors, cell))

    @property
    def grammar(self) -> str:
        """``MODALITY/DELAY`` style description of ``trial_type``."""
        return "/".join(f.name.upper() for f in self.factors)

    def describe(self) -> str:
        """``modality (egocentric, haptic, exocentric) × delay (0.0 s, ...)``."""
        return " × ".join(f"{f.name} ({', '.join(f.fmt(v) for v in f.levels)})"
                          for f in self.factors)


#: The paper's design: 3 modalities × 4 delays.
PAPER_DESIGN = DesignConfig()
