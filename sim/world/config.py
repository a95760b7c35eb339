"""Configuration of the procedural facility: an ordered list of sections, read from TOML.

Every default lives here. A facility TOML holds the top-level keys of
:class:`FacilityConfig` and one ``[[sections]]`` table per section, in route
order; ``sim/world/presets/`` holds the default facility (about 100 m of
route) and a small one for tests (about 35 m).
"""

from __future__ import annotations

import os
from importlib import resources
from typing import Literal

from pydantic import Field, model_validator

from nirsflow.config import StrictModel, load_toml
from nirsflow.errors import UserError

SectionKind = Literal["corridor", "room", "narrow"]
Turn = Literal["left", "right", "straight", "random"]
Obstacle = Literal["pipe_run", "beams", "crossing_pipes", "tanks", "pipe_rack"]


class EnvelopeConfig(StrictModel):
    """The vehicle body the passages are sized for, m.

    BlueROV2 Heavy frame: 457 × 575 × 254 mm (L × W × H), Blue Robotics
    BlueROV2 technical details (bluerobotics.com/store/rov/bluerov2/); the
    Heavy retrofit keeps the frame.
    """

    length: float = Field(0.457, gt=0)
    width: float = Field(0.575, gt=0)
    height: float = Field(0.254, gt=0)


class SectionConfig(StrictModel):
    """One straight piece of the route.

    ``clearance`` is the free margin kept around the vehicle body on the
    centerline, on each side and above/below (m): obstacles never come
    closer. A ``narrow`` section is exactly ``envelope.width + 2·clearance``
    wide and ``envelope.height + 2·clearance`` high; ``width`` and ``height``
    are ignored for it. ``turn`` is the turn taken at the end of the
    section (``random``: drawn from the seed, avoiding overlaps).
    """

    kind: SectionKind = "corridor"
    length: float = Field(10.0, gt=0.5)
    width: float = Field(2.0, gt=0)
    height: float = Field(2.0, gt=0)
    clearance: float = Field(0.5, gt=0)
    turn: Turn = "straight"
    obstacles: tuple[Obstacle, ...] = ()


class FacilityConfig(StrictModel):
    """A facility: sections in route order plus shared dimensions (m)."""

    name: str = "facility"
    wall_thickness: float = Field(0.2, gt=0)
    start_margin: float = Field(1.5, ge=0, description="free water behind the start, m")
    target_radius: float = Field(0.75, gt=0)
    end_margin: float = Field(1.0, ge=0, description="free water beyond the target centre, m")
    envelope: EnvelopeConfig = EnvelopeConfig()
    sections: tuple[SectionConfig, ...] = Field(min_length=1)

    @model_validator(mode="after")
    def _check_fit(self) -> FacilityConfig:
        env = self.envelope
        for i, s in enumerate(self.sections):
            if s.kind == "narrow":
                continue
            if s.width < env.width + 2 * s.clearance or s.height < env.height + 2 * s.clearance:
                raise ValueError(
                    f"section {i} ({s.kind}) is {s.width} × {s.height} m, too small for the "
                    f"vehicle ({env.width} × {env.height} m) with clearance {s.clearance} m")
        return self

    def section_width(self, s: SectionConfig) -> float:
        """Free width of a section, m."""
        return self.envelope.width + 2 * s.clearance if s.kind == "narrow" else s.width

    def section_height(self, s: SectionConfig) -> float:
        """Free height of a section, m."""
        return self.envelope.height + 2 * s.clearance if s.kind == "narrow" else s.height


PRESETS = ("default", "small")


def load_facility_config(path: str | os.PathLike) -> FacilityConfig:
    """Read a facility TOML (raises :class:`UserError` on a missing file or bad key)."""
    return load_toml(path, FacilityConfig)


def preset(name: str = "default") -> FacilityConfig:
    """A facility shipped in ``sim/world/presets/``: ``"default"`` (~100 m) or ``"small"`` (~35 m)."""
    if name not in PRESETS:
        raise UserError(f"unknown facility preset '{name}'", hint=f"use one of {', '.join(PRESETS)}")
    ref = resources.files("sim.world") / "presets" / f"{name}.toml"
    with resources.as_file(ref) as p:
        return load_facility_config(p)
