"""The haptic station: the egocentric screen plus the vibrotactile suit (paper III-D).

The suit's drive is computed at the vehicle at the log rate
(:class:`sim.haptics.HapticDisplay`) and reaches the operator through the
telemetry delay or at once (``haptics.through_telemetry_delay``); what the
suit plays is what the operator feels, and it is what ``/haptics/intensity``
logs as intensity for this station (the other stations log zeros).
"""

from __future__ import annotations

import numpy as np

from nirsflow.vocabulary import Modality

from ..link import DelayLine
from .base import StationContext
from .egocentric import EgocentricStation

__all__ = ["HapticStation"]


class HapticStation(EgocentricStation):
    """The ROV camera's screen and the suit."""

    modality: Modality = "haptic"
    haptic_suit: bool = True

    def __init__(self, context: StationContext) -> None:
        super().__init__(context)
        through = context.config.haptics.through_telemetry_delay
        self._cues: DelayLine[np.ndarray] = DelayLine(
            context.telemetry_s if through else 0.0, initial=np.zeros(context.n_actuators))

    def send_cues(self, t_ns: int, intensity: np.ndarray) -> None:
        self._cues.send(t_ns, intensity)

    def felt(self, t_ns: int) -> np.ndarray | None:
        return self._cues.receive(t_ns)
