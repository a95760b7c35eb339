"""Tests for sim.link: delay lines exact in simulation time."""

from __future__ import annotations

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from sim.link import DelayLine, LinkConfig, link_delays, seconds_to_ns


def _reference(sends: list[tuple[int, int]], t_ns: int, delay_ns: int, initial=None):
    """Brute force: the value of the latest message with send time <= t - delay."""
    held = initial
    best = None
    for t_send, value in sends:
        if t_send + delay_ns <= t_ns and (best is None or t_send >= best):
            best, held = t_send, value
    return held


@pytest.mark.parametrize("delay_s", [0.0, 0.2, 0.5, 1.0])
def test_study_delays_exact_on_a_360_hz_clock(delay_s):
    # sender at 90 Hz, receiver at 360 Hz over 10 s: the message of sender
    # tick k is held from receiver tick 4k + 360·D onwards, never earlier.
    line = DelayLine(delay_s, initial=-1)
    lag_ticks = round(360 * delay_s)
    for j in range(3600):
        t_ns = round(j * 1e9 / 360)
        if j % 4 == 0:
            line.send(t_ns, j // 4)
        got = line.receive(t_ns)
        expected = -1 if j < lag_ticks else (j - lag_ticks) // 4
        assert got == expected, (j, got, expected)


def test_zero_delay_is_visible_at_once():
    line = DelayLine(0.0)
    assert line.receive(0) is None
    line.send(5, "a")
    assert line.receive(5) == "a"
    assert line.held_sent_ns == 5


def test_delivery_boundary_is_inclusive_and_exact():
    line = DelayLine(0.5)
    line.send(1_000, "x")
    assert line.receive(1_000 + 500_000_000 - 1) is None
    assert line.receive(1_000 + 500_000_000) == "x"


@settings(max_examples=200, deadline=None)
@given(
    delay_ms=st.integers(0, 2000),
    gaps=st.lists(st.integers(0, 400_000_000), min_size=1, max_size=40),
    probes=st.lists(st.integers(0, 3_000_000_000), min_size=1, max_size=40),
)
def test_matches_brute_force_reference(delay_ms, gaps, probes):
    delay_s = delay_ms / 1000
    line = DelayLine(delay_s, initial="none")
    sends, t = [], 0
    for i, g in enumerate(gaps):
        t += g
        sends.append((t, i))
    events = sorted([(ts, 0, v) for ts, v in sends] + [(p, 1, None) for p in probes])
    done = []
    for ts, kind, value in events:
        if kind == 0:
            line.send(ts, value)
            done.append((ts, value))
        else:
            assert line.receive(ts) == _reference(done, ts, seconds_to_ns(delay_s), "none")


def test_send_times_must_not_decrease():
    line = DelayLine(0.1)
    line.send(10, 1)
    with pytest.raises(ValueError):
        line.send(9, 2)


@pytest.mark.parametrize("bad", [-0.1, float("nan"), float("inf")])
def test_bad_delay_rejected(bad):
    with pytest.raises(ValueError):
        DelayLine(bad)
    with pytest.raises(ValueError):
        link_delays(bad, LinkConfig())


@pytest.mark.parametrize(
    ("split", "expected"),
    [
        ("split", (0.5, 0.5)),
        ("each", (1.0, 1.0)),
        ("control", (1.0, 0.0)),
        ("telemetry", (0.0, 1.0)),
    ],
)
def test_link_delays_split(split, expected):
    assert link_delays(1.0, LinkConfig(split=split)) == pytest.approx(expected)


def test_link_delays_extra_latency_per_link():
    cfg = LinkConfig(split="split", control_extra_s=0.05, telemetry_extra_s=0.1)
    assert link_delays(0.2, cfg) == pytest.approx((0.15, 0.2))


def test_link_config_rejects_unknown_keys():
    with pytest.raises(Exception, match="extra"):
        LinkConfig.model_validate({"splitt": "each"})


def test_next_delivery_time():
    line = DelayLine(0.25)
    assert line.next_delivery_ns() is None
    line.send(100, "a")
    line.send(200, "b")
    assert line.next_delivery_ns() == 100 + 250_000_000
    line.receive(100 + 250_000_000)
    assert line.next_delivery_ns() == 200 + 250_000_000
    assert len(line) == 1
