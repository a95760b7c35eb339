"""The project's domain words, each defined once (BRIEF: one typed vocabulary per word).

``Modality`` is the paper's assistance modality (III, IV-A): the onboard
camera alone, the onboard camera with the vibrotactile suit, or the DAVS
camera's view of the 3DGS map. Everything else — the analysis's tables, the
study folder's ``trial_type``, the simulator's stations and synthetic
participants — imports it from here (``nirsflow`` never imports ``sim``, so
the definition lives on this side).
"""

from __future__ import annotations

from typing import Literal, get_args

__all__ = ["MODALITIES", "Modality", "check_modality"]

Modality = Literal["egocentric", "haptic", "exocentric"]
"""An assistance modality; dispatch on it with ``match`` + :func:`typing.assert_never`."""

MODALITIES: tuple[Modality, ...] = get_args(Modality)
"""The modalities in the order tables, figures and study configs use."""


def check_modality(value: str) -> Modality:
    """``value`` as a :data:`Modality`, or ValueError naming the choices."""
    if value not in MODALITIES:
        raise ValueError(f"unknown modality {value!r}; use one of {', '.join(MODALITIES)}")
    return value  # type: ignore[return-value]
