"""Haptic suit drivers: the 8 sector intensities of a tick onto a real vest (paper III-D; issue 15, point 3).

**The interface** (:class:`SuitDriver`) is two calls, so another device is one class:

- ``play(intensity, t_query) -> float``: drive the suit with one tick's
  intensities (shape (N,), each in [0, 1], sector order of
  :mod:`sim.haptics`: front_left, left, rear_left, rear_right, right,
  front_right, top, bottom); ``t_query`` is ``time.perf_counter()`` taken just
  before that tick's clearance query. Returns the latency query → message
  sent, s. Must not block longer than a tick (11 ms at 90 Hz).
- ``close()``: stop every motor and release the device.

:class:`SuitLatencyLog` records each tick's latency and drive; the session
writes it beside the trial log (``…_run-RR_suit.tsv``).

**bHaptics** (:class:`BHapticsPlayerDriver`): the bHaptics Player's local
WebSocket (``ws://127.0.0.1:15881/v2/feedbacks``), as the public SDKs speak it
(tact-python's ``better_haptic_player.submit_dot``, the C++ SDK's
``SubmitRequest``): one JSON text message per tick::

    {"Submit": [{"Type": "frame", "Key": "nirsflow-VestFront",
                 "Frame": {"position": "VestFront", "durationMillis": 100,
                           "dotPoints": [{"index": 4, "intensity": 37}, ...]}},
                {"Type": "frame", "Key": "nirsflow-VestBack", ...}]}

intensity 0–100 (rounded). A frame lasts ``durationMillis`` unless the next one
(same key) replaces it, so a dropped message cannot leave a motor running for
long. TactSuit X40/X16 vests have 20 motors per side, 4 columns × 5 rows,
index = row × 4 + column, row 0 at the shoulders, column 0 at the left of
the side *as seen from outside* (front: the wearer's right; back: the
wearer's left). :data:`X40_MAP` puts each sector on the motors over the body
part of :mod:`sim.haptics`' torso table; pass another ``motor_map`` for
another layout.
"""

from __future__ import annotations

import json
import logging
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np

__all__ = ["BHAPTICS_URL", "BHapticsPlayerDriver", "NullSuit", "SuitDriver", "SuitLatencyLog",
           "X40_MAP", "bhaptics_message"]

logger = logging.getLogger(__name__)

BHAPTICS_URL = "ws://127.0.0.1:15881/v2/feedbacks"
"""The bHaptics Player's local feedback socket (port 15881, path /v2/feedbacks)."""

MotorMap = Mapping[int, Sequence[tuple[str, int]]]

X40_MAP: dict[int, tuple[tuple[str, int], ...]] = {
    0: tuple(("VestFront", i) for i in (6, 7, 10, 11)),            # front_left → left chest
    1: (("VestFront", 15), ("VestFront", 19), ("VestBack", 12), ("VestBack", 16)),  # left flank
    2: tuple(("VestBack", i) for i in (4, 5, 8, 9)),               # rear_left → left upper back
    3: tuple(("VestBack", i) for i in (6, 7, 10, 11)),             # rear_right → right upper back
    4: (("VestFront", 12), ("VestFront", 16), ("VestBack", 15), ("VestBack", 19)),  # right flank
    5: tuple(("VestFront", i) for i in (4, 5, 8, 9)),              # front_right → right chest
    6: tuple((side, i) for side in ("VestFront", "VestBack") for i in range(4)),  # top → shoulders
    7: tuple(("VestFront", i) for i in (13, 14, 17, 18)),          # bottom → lower abdomen
}
"""Sector → (side, motor index) of a TactSuit X40 (see the module docstring)."""


class SuitDriver(Protocol):
    """A vibrotactile suit (see the module docstring)."""

    def play(self, intensity: np.ndarray, t_query: float) -> float:
        ...

    def close(self) -> None:
        ...


class NullSuit:
    """No suit: measures only the time to here."""

    def play(self, intensity: np.ndarray, t_query: float) -> float:
        return time.perf_counter() - t_query

    def close(self) -> None:
        return None


def bhaptics_message(intensity: np.ndarray, motor_map: MotorMap = X40_MAP, *,
                     duration_ms: int = 100, key_prefix: str = "nirsflow") -> str:
    """The Player ``Submit`` message of one tick's sector intensities (JSON text)."""
    level = np.clip(np.nan_to_num(np.asarray(intensity, float), nan=0.0), 0.0, 1.0)
    dots: dict[str, dict[int, int]] = {}
    for sector, motors in motor_map.items():
        value = int(round(100.0 * level[sector])) if sector < level.size else 0
        for side, index in motors:
            side_dots = dots.setdefault(side, {})
            side_dots[index] = max(side_dots.get(index, 0), value)
    submit = [{"Type": "frame", "Key": f"{key_prefix}-{side}",
               "Frame": {"position": side, "durationMillis": int(duration_ms),
                         "dotPoints": [{"index": i, "intensity": v} for i, v in sorted(d.items())]}}
              for side, d in sorted(dots.items())]
    return json.dumps({"Submit": submit}, separators=(",", ":"))


class BHapticsPlayerDriver:
    """Drives a bHaptics vest through the bHaptics Player's local WebSocket.

    Parameters
    ----------
    url : str
        The Player's socket (default :data:`BHAPTICS_URL`; loopback only).
    motor_map : mapping, default X40_MAP
    duration_ms : int, default 100
        How long a frame plays unless replaced (≥ a few ticks).
    open_timeout_s : float, default 2
    """

    def __init__(self, url: str = BHAPTICS_URL, *, motor_map: MotorMap = X40_MAP,
                 duration_ms: int = 100, open_timeout_s: float = 2.0) -> None:
        from websockets.sync.client import connect

        from nirsflow.errors import UserError

        self.url, self.motor_map, self.duration_ms = url, dict(motor_map), int(duration_ms)
        try:
            self._connection = connect(url, open_timeout=open_timeout_s, compression=None)
            self._ws = self._connection.__enter__()
        except (OSError, TimeoutError) as err:
            raise UserError(f"cannot reach the bHaptics Player at {url} ({err})",
                            hint="start bHaptics Player and connect the vest, or run with "
                                 "--suit none") from None
        sock = self._ws.socket
        try:
            import socket

            sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        except OSError:
            pass

    def play(self, intensity: np.ndarray, t_query: float) -> float:
        self._ws.send(bhaptics_message(intensity, self.motor_map, duration_ms=self.duration_ms))
        return time.perf_counter() - t_query

    def close(self) -> None:
        try:
            self._ws.send(bhaptics_message(np.zeros(8), self.motor_map, duration_ms=1))
        except Exception:  # noqa: BLE001 — the Player may be gone already
            pass
        self._connection.__exit__(None, None, None)


@dataclass
class SuitLatencyLog:
    """Per-tick query → send latency and drive of one trial."""

    t_log_s: list[float] = field(default_factory=list)
    latency_s: list[float] = field(default_factory=list)
    intensity: list[np.ndarray] = field(default_factory=list)

    def add(self, log_ns: int, latency_s: float, intensity: np.ndarray) -> None:
        self.t_log_s.append(log_ns / 1e9)
        self.latency_s.append(float(latency_s))
        self.intensity.append(np.asarray(intensity, float).copy())

    def percentile_ms(self, q: float) -> float:
        return float(np.percentile(np.asarray(self.latency_s) * 1e3, q)) if self.latency_s else float("nan")

    def tsv(self) -> str:
        """``t_s, latency_ms, i0 … i7`` as TSV text."""
        n = len(self.intensity[0]) if self.intensity else 8
        head = "\t".join(["t_s", "latency_ms"] + [f"i{k}" for k in range(n)])
        rows = [head] + ["\t".join([f"{t:.6f}", f"{1e3 * lat:.4f}"] + [f"{v:.6g}" for v in i])
                         for t, lat, i in zip(self.t_log_s, self.latency_s, self.intensity)]
        return "\n".join(rows) + "\n"
