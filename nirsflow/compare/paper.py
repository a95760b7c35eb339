"""The paper-values file: a paper's published cells and significance claims (TOML).

A paper-values file (e.g. ``studies/subsea-davs/paper_values.toml``) holds a
transcription of a paper's results for comparison only: Table I cells
(mean ± SD), RMSE cells, and every significance claim with its kind
(``pair``, ``omnibus``, ``omnibus_ns``, ``none_significant``,
``delay_effect``). Each claim is classed by how the paper makes it:

- ``stated``: the paper's text says it (with its p, r or W where printed);
- ``implied``: inferred from what the paper leaves out (``implied = true``, e.g.
  Table II listing only significant contrasts);
- ``derived``: computed from the paper's printed numbers rather than said
  (``delay_effect`` claims read off Table I's means, by default).

``basis = "stated" | "implied" | "derived"`` in a claim overrides that default.
"""

from __future__ import annotations

from pathlib import Path
from typing import Literal

from pydantic import Field, ValidationError, model_validator

from ..config import StrictModel, read_toml
from ..errors import UserError

__all__ = ["Claim", "ClaimBasis", "PaperValues", "load_paper"]

Modality = Literal["egocentric", "haptic", "exocentric"]
ClaimKind = Literal["pair", "omnibus", "omnibus_ns", "none_significant", "delay_effect"]
ClaimBasis = Literal["stated", "implied", "derived"]


class MeanSD(StrictModel):
    mean: float
    sd: float = Field(ge=0)


class Table1Cell(StrictModel):
    delay: float
    modality: Modality
    completion_time_s: MeanSD
    average_speed_m_s: MeanSD
    collision_rate_pct: MeanSD


class RmseCell(StrictModel):
    delay: float
    modality: Modality
    mean: float
    sd: float = Field(ge=0)


class Table1(StrictModel):
    section: str
    cells: list[Table1Cell]


class Rmse(StrictModel):
    section: str
    cells: list[RmseCell]


class Claim(StrictModel):
    """One significance statement of the paper (kinds: see the module docstring)."""

    id: str
    section: str
    measure: str
    kind: ClaimKind
    text: str
    roi: str = ""
    delay: float | None = None
    lower: Modality | None = None
    higher: Modality | None = None
    pairs: list[tuple[Modality, Modality]] | None = None
    direction: Literal["increase", "decrease"] | None = None
    statistic: float | None = None
    df: int | None = None
    p: float | None = Field(default=None, ge=0, le=1)
    r: float | None = None
    effect_size: float | None = None
    implied: bool = False
    basis: ClaimBasis | None = None

    @property
    def claim_class(self) -> ClaimBasis:
        """``stated``, ``implied`` or ``derived`` (see the module docstring)."""
        if self.basis is not None:
            return self.basis
        if self.implied:
            return "implied"
        return "derived" if self.kind == "delay_effect" else "stated"

    @model_validator(mode="after")
    def _fields_of_kind(self) -> Claim:
        if self.kind == "delay_effect":
            if self.direction is None or self.delay is not None:
                raise ValueError(f"claim {self.id}: delay_effect needs direction and no delay")
        elif self.delay is None:
            raise ValueError(f"claim {self.id}: {self.kind} needs a delay")
        if self.kind == "pair" and (self.lower is None or self.higher is None
                                    or self.lower == self.higher):
            raise ValueError(f"claim {self.id}: pair needs two different modalities lower, higher")
        return self


class Source(StrictModel):
    paper: str
    sections: str
    participants: int
    alpha: float = Field(gt=0, lt=1)


class PaperValues(StrictModel):
    """The whole of ``paper_values.toml``."""

    source: Source
    notes: dict[str, str] = {}
    table1: Table1
    rmse: Rmse
    claims: list[Claim]

    @model_validator(mode="after")
    def _unique(self) -> PaperValues:
        ids = [c.id for c in self.claims]
        if len(set(ids)) != len(ids):
            raise ValueError("claim ids must be unique")
        cells = [(c.delay, c.modality) for c in self.table1.cells]
        if len(set(cells)) != len(cells):
            raise ValueError("table1 has a delay × modality cell twice")
        return self


def load_paper(path: str | Path) -> PaperValues:
    """Read and check ``paper_values.toml``; any problem is a one-line :class:`UserError`."""
    data = read_toml(path, what="paper values file")
    try:
        return PaperValues.model_validate(data)
    except ValidationError as err:
        first = err.errors()[0]
        loc = ".".join(str(x) for x in first["loc"]) or "<root>"
        raise UserError(f"invalid paper values: '{loc}': {first['msg']}", path=path) from None

