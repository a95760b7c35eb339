"""The session protocol: the steps one participant goes through (paper IV-B; issue 15).

::

    instructions → practice trial → [baseline, trial, rest] × 12 (last rest: end_rest_s)

The trials come in the participant's row of the study's balanced Latin square
(:func:`sim.study.participant_order`), the durations from ``[protocol]`` of the
study TOML — the synthetic session's protocol (:func:`sim.study.simulate_participant`)
with the two steps a person needs in front (the instructions, held until the
experimenter starts; a practice trial, run 0, logged beside the session but not in
``events.tsv``).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

from sim.physio.session import condition_label
from sim.study import StudyConfig, participant_order

__all__ = ["PRACTICE_CONDITION", "Step", "StepKind", "session_plan"]

StepKind = Literal["instructions", "practice", "baseline", "trial", "rest"]

PRACTICE_CONDITION = ("egocentric", 0.0)
"""The practice trial's condition: the plain camera without delay (the controls, not a condition)."""


@dataclass(frozen=True)
class Step:
    """One step of a session.

    Attributes
    ----------
    kind : StepKind
    run : int
        The trial's run (1…12) for ``trial`` and the baseline/rest around it; 0 for the practice.
    duration_s : float or None
        Planned length of a timed step (baseline, rest), s; None for steps that end on their own.
    modality, delay_s
        The condition of a trial or practice step (else None).
    """

    kind: StepKind
    run: int = 0
    duration_s: float | None = None
    modality: str | None = None
    delay_s: float | None = None

    @property
    def key(self) -> str:
        """A name unique in the session, e.g. ``trial-05``, ``rest-05``, ``practice``."""
        return self.kind if self.kind in ("instructions", "practice") else f"{self.kind}-{self.run:02d}"

    @property
    def trial_type(self) -> str | None:
        """BIDS ``trial_type`` of a trial (``haptic/0.5``), None for other steps."""
        if self.modality is None or self.delay_s is None:
            return None
        return condition_label(self.modality, self.delay_s)


def session_plan(config: StudyConfig, participant: int, *, practice: bool = True) -> list[Step]:
    """The steps of participant ``participant``'s session (1-based), in order."""
    proto = config.protocol
    steps = [Step("instructions")]
    if practice:
        steps.append(Step("practice", 0, modality=PRACTICE_CONDITION[0], delay_s=PRACTICE_CONDITION[1]))
    order = participant_order(config.study, participant)
    for run, (modality, delay) in enumerate(order, start=1):
        steps.append(Step("baseline", run, duration_s=proto.baseline_s))
        steps.append(Step("trial", run, modality=modality, delay_s=float(delay)))
        last = run == len(order)
        steps.append(Step("rest", run, duration_s=proto.end_rest_s if last else proto.rest_s))
    return steps
