"""Operator stations: one per modality, chosen once when a trial starts (paper III, IV-A).

A station is what sits in front of the operator: the egocentric station's
screen shows the ROV camera; the haptic station adds the vibrotactile suit;
the exocentric station's screen shows the DAVS camera's render of the 3DGS
map with the vehicle's box drawn in. Each owns its perception (the
:class:`~sim.operator.perception.View` the synthetic operator watches), its
cues (what the suit makes the operator feel), and its log topics. The trial
loop (:func:`sim.trial.run_trial`) knows stations only through
:class:`Station`; :func:`build_station` is the one place the modality is
dispatched on.
"""

from __future__ import annotations

from typing import assert_never

from nirsflow.vocabulary import Modality

from .base import Station, StationContext
from .egocentric import EgocentricStation
from .exocentric import ExocentricStation, MapRenderer
from .haptic import HapticStation
from .maps import CloudMap, ExoMap, TimedMapSource, survey_source

__all__ = [
    "CloudMap",
    "EgocentricStation",
    "ExoMap",
    "ExocentricStation",
    "HapticStation",
    "MapRenderer",
    "Station",
    "StationContext",
    "TimedMapSource",
    "build_station",
    "survey_source",
]


def build_station(modality: Modality, context: StationContext) -> Station:
    """The station of ``modality`` for one trial."""
    match modality:
        case "egocentric":
            return EgocentricStation(context)
        case "haptic":
            return HapticStation(context)
        case "exocentric":
            return ExocentricStation(context, exo_map=_exo_map(context))
        case _:
            assert_never(modality)


def _exo_map(context: StationContext) -> ExoMap | None:
    """The exocentric map ``TrialConfig.exo_map`` names (None: the station's mesh stand-in)."""
    match context.config.exo_map:
        case "mesh":
            return None
        case "survey":
            return survey_source(context.facility, context.config)
        case _:
            assert_never(context.config.exo_map)
