"""Taps: what listens to a running session beside the log (LSL, the suit, the console).

A tap may have any of ``sync(log_ns, event, detail)``, ``image(log_ns, camera,
jpeg)``, ``haptics(log_ns, felt, t_query)`` (from the trial loop,
:mod:`sim.session.trial_loop`), ``marker(session_s, event, detail)``,
``begin(step, spec, paths)`` and ``end(step)`` (from the runner,
:mod:`sim.session.runner`). :class:`Taps` fans one call out to several.
"""

from __future__ import annotations

import logging
from typing import Any

import numpy as np

from nirsflow.io import atomic_write_text

from .suit import SuitDriver, SuitLatencyLog

__all__ = ["SuitTap", "Taps"]

logger = logging.getLogger(__name__)

_METHODS = ("sync", "image", "haptics", "marker", "begin", "end")


class Taps:
    """Several taps as one."""

    def __init__(self, *taps: Any) -> None:
        self.taps = [t for t in taps if t is not None]

    def __getattr__(self, name: str):
        if name not in _METHODS:
            raise AttributeError(name)

        def call(*args, **kwargs):
            for t in self.taps:
                fn = getattr(t, name, None)
                if fn is not None:
                    fn(*args, **kwargs)
        return call


class SuitTap:
    """Drives the suit in haptic trials and logs each tick's query → send latency.

    The latency of every tick goes to ``…_run-RR_suit.tsv`` beside the trial's
    log (``t_s, latency_ms, i0 … i7``); p50/p99 are logged at the trial's end.
    """

    def __init__(self, driver: SuitDriver) -> None:
        self.driver = driver
        self.log: SuitLatencyLog | None = None
        self.path = None
        self.logs: dict[int, SuitLatencyLog] = {}

    def begin(self, step, spec, paths) -> None:
        if spec.modality == "haptic":
            self.log = SuitLatencyLog()
            self.path = paths.suit_tsv(step.run)
        else:
            self.log = None

    def haptics(self, log_ns: int, felt: np.ndarray, t_query: float) -> None:
        if self.log is None:
            return
        latency = self.driver.play(felt, t_query)
        self.log.add(log_ns, latency, felt)

    def end(self, step) -> None:
        if self.log is None:
            return
        self.logs[step.run] = self.log
        if self.log.latency_s:
            atomic_write_text(self.path, self.log.tsv())
            logger.info("run %d: suit latency query→send p50 %.2f ms, p99 %.2f ms (goal < 20 ms)",
                        step.run, self.log.percentile_ms(50), self.log.percentile_ms(99))
        self.log = None
