"""Communication links: delay lines for the control and telemetry channels (paper IV-A).

The study injects an artificial latency D ∈ {0, 0.2, 0.5, 1.0} s "into the
control and telemetry loop". A :class:`DelayLine` models one channel: a
message sent at simulation time ``t`` is delivered at ``t + delay`` and the
receiver holds the latest delivered message (zero-order hold), as a ROS
subscriber does. Times are integer nanoseconds, so delivery is exact in
simulation time for any delay (no floating-point drift over a long trial).

How the condition's delay D is shared between the two channels is a study
choice the paper leaves open (see ``DESIGN.md``, "Delay convention"):
:class:`LinkConfig` ``split``:

- ``"split"`` (default): D/2 on each link, so the loop latency the operator
  feels (command → vehicle → telemetry → operator) is D. This reads the
  paper's "latency injected into the control and telemetry loop" as the
  loop's latency and matches its modest slow-down at 1.0 s (Table I:
  +16 % completion time), which a 2 s round trip would not give.
- ``"each"``: D on each link (round trip 2D).
- ``"control"`` / ``"telemetry"``: all of D on one link, none on the other.

``control_extra_s`` and ``telemetry_extra_s`` add a fixed base latency per
link on top (default 0), for a link that is slow even in the 0 s condition.
"""

from __future__ import annotations

import math
from collections import deque
from typing import Generic, Literal, TypeVar

from pydantic import Field

from nirsflow.config import StrictModel

__all__ = ["DelayLine", "LinkConfig", "link_delays", "seconds_to_ns"]

T = TypeVar("T")

NS_PER_S = 1_000_000_000


def seconds_to_ns(seconds: float) -> int:
    """Seconds → integer nanoseconds, rounded to the nearest nanosecond."""
    return int(round(seconds * NS_PER_S))


class LinkConfig(StrictModel):
    """How a condition's delay is applied to the two links.

    Attributes
    ----------
    split : {"split", "each", "control", "telemetry"}, default="split"
        ``"split"``: D/2 per link (round trip D); ``"each"``: D per link
        (round trip 2D); ``"control"`` / ``"telemetry"``: D on that link only.
    control_extra_s, telemetry_extra_s : float, default=0.0
        Fixed base latency added to each link, seconds.
    """

    split: Literal["split", "each", "control", "telemetry"] = "split"
    control_extra_s: float = Field(0.0, ge=0.0)
    telemetry_extra_s: float = Field(0.0, ge=0.0)


def link_delays(delay_s: float, config: LinkConfig) -> tuple[float, float]:
    """The (control, telemetry) delays in seconds for a condition's delay ``delay_s``.

    Parameters
    ----------
    delay_s : float
        The condition's delay D, seconds (≥ 0).
    config : LinkConfig
        How D is shared between the links.

    Returns
    -------
    control_s, telemetry_s : float
        Delay of the operator → vehicle and vehicle → operator links, seconds.
    """
    if not (math.isfinite(delay_s) and delay_s >= 0.0):
        raise ValueError(f"delay must be finite and >= 0 s, got {delay_s!r}")
    share = {
        "split": (0.5, 0.5),
        "each": (1.0, 1.0),
        "control": (1.0, 0.0),
        "telemetry": (0.0, 1.0),
    }[config.split]
    return (
        share[0] * delay_s + config.control_extra_s,
        share[1] * delay_s + config.telemetry_extra_s,
    )


class DelayLine(Generic[T]):
    """A channel that delivers each message exactly ``delay_s`` after it was sent.

    The receiver sees the most recent message whose delivery time has come
    (zero-order hold). Before anything is delivered it sees ``initial``.

    Parameters
    ----------
    delay_s : float
        Latency of the channel, seconds (≥ 0). Converted once to integer
        nanoseconds; all further arithmetic is on integers.
    initial : object, optional
        What the receiver holds before the first delivery.

    Notes
    -----
    ``send`` times must not decrease. A message sent at ``t`` is visible to
    ``receive(t2)`` for every ``t2 >= t + delay``, until a later message's
    delivery time has come. With ``delay_s = 0`` a message is visible at the
    instant it is sent.
    """

    def __init__(self, delay_s: float, *, initial: T | None = None) -> None:
        if not (math.isfinite(delay_s) and delay_s >= 0.0):
            raise ValueError(f"delay must be finite and >= 0 s, got {delay_s!r}")
        self.delay_ns = seconds_to_ns(delay_s)
        self._queue: deque[tuple[int, T]] = deque()
        self._held: T | None = initial
        self._held_sent_ns: int | None = None
        self._last_sent_ns: int | None = None

    @property
    def delay_s(self) -> float:
        """The channel's latency, seconds."""
        return self.delay_ns / NS_PER_S

    def send(self, t_ns: int, message: T) -> None:
        """Put ``message`` on the line at simulation time ``t_ns`` (integer ns)."""
        if self._last_sent_ns is not None and t_ns < self._last_sent_ns:
            raise ValueError(f"send times must not decrease: {t_ns} < {self._last_sent_ns}")
        self._last_sent_ns = t_ns
        self._queue.append((t_ns, message))

    def receive(self, t_ns: int) -> T | None:
        """What the receiver holds at simulation time ``t_ns``: the latest delivered message."""
        due = t_ns - self.delay_ns
        queue = self._queue
        while queue and queue[0][0] <= due:
            self._held_sent_ns, self._held = queue.popleft()
        return self._held

    def next_delivery_ns(self) -> int | None:
        """Delivery time of the oldest message still in flight (None if none), ns."""
        return self._queue[0][0] + self.delay_ns if self._queue else None

    @property
    def held_sent_ns(self) -> int | None:
        """Send time of the message the receiver holds (None before the first delivery)."""
        return self._held_sent_ns

    def __len__(self) -> int:
        """Number of messages in flight."""
        return len(self._queue)
