"""Traits of one synthetic participant: seeded random effects (skill, reaction time, caution).

Participants differ by random effects drawn once per participant from
``SeedSequence([study_seed, participant_index])`` (DESIGN.md, "Synthetic
participants"), so the same person brings the same traits to all 12 trials.
Controller parameters of real operators vary by roughly ±20–30 % across people
(REFERENCES.md, "Synthetic operator", marked *check*); the defaults in
:class:`~sim.operator.config.PopulationConfig` follow that.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np

from .config import PopulationConfig

__all__ = ["OperatorTraits"]


def _lognormal(rng: np.random.Generator, mean: float, sd: float) -> float:
    """One log-normal draw with population mean ``mean`` and log-SD ``sd``."""
    return float(mean * math.exp(sd * rng.standard_normal() - 0.5 * sd * sd))


@dataclass(frozen=True)
class OperatorTraits:
    """The random effects of one participant.

    Attributes
    ----------
    skill : float
        1 for the average participant; scales cruise speed, crossover
        frequency and the extrapolation of delayed telemetry, and divides
        judgement noise.
    reaction_time_s : float
        Visual reaction time, s.
    haptic_reaction_time_s : float
        Reaction time to a tactile cue, s.
    caution : float
        1 for the average participant; scales the margin kept from walls.
    """

    skill: float = 1.0
    reaction_time_s: float = 0.3
    haptic_reaction_time_s: float = 0.21
    caution: float = 1.0

    @classmethod
    def draw(
        cls, rng: np.random.Generator, config: PopulationConfig | None = None
    ) -> OperatorTraits:
        """Draw one participant's traits.

        Parameters
        ----------
        rng : numpy.random.Generator
            Seeded from ``SeedSequence([study_seed, participant_index])``.
        config : PopulationConfig, optional
            Population means and spreads (defaults if omitted).
        """
        cfg = PopulationConfig() if config is None else config
        skill = _lognormal(rng, 1.0, cfg.skill_sd)
        rt = _lognormal(rng, cfg.reaction_time_s, cfg.reaction_time_sd)
        caution = _lognormal(rng, 1.0, cfg.caution_sd)
        return cls(
            skill=skill,
            reaction_time_s=rt,
            haptic_reaction_time_s=rt * cfg.haptic_rt_ratio,
            caution=caution,
        )

    def as_dict(self) -> dict[str, float]:
        """The traits as a plain dict (for the log's metadata)."""
        return asdict(self)
