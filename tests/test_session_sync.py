"""Tests for the session's sync and suit: LSL markers against the MCAP /sync topic, and the
bHaptics Player driver against a fake Player on loopback (issue 15, points 3 and 4)."""

from __future__ import annotations

import json
import threading
from types import SimpleNamespace

import numpy as np
import pytest

from nirsflow.io.trial_log import read_trial_log
from sim.session import SimulatedClock, SyntheticPilot, run_piloted_trial
from sim.session.lsl import TRIGGER_CODES, LslMarkerTap
from sim.session.runner import session_paths
from sim.session.suit import X40_MAP, BHapticsPlayerDriver
from sim.session.taps import SuitTap, Taps
from sim.trial import TrialConfig, TrialSpec
from sim.world import FacilityConfig, SectionConfig

# tests/test_trial.py's tiny facility: a narrow passage makes the suit buzz
TINY = FacilityConfig(name="tiny", sections=(
    SectionConfig(kind="corridor", length=6.0, obstacles=("pipe_run",), turn="left"),
    SectionConfig(kind="narrow", length=3.0, clearance=0.3),
    SectionConfig(kind="corridor", length=5.0, width=1.8, height=1.8, clearance=0.45,
                  obstacles=("crossing_pipes",)),
))


class FakePlayer:
    """A bHaptics Player stand-in: a WebSocket server on 127.0.0.1 at /v2/feedbacks recording messages."""

    def __init__(self) -> None:
        from websockets.sync.server import serve

        self.messages: list[str] = []
        self.paths: list[str] = []
        self.server = serve(self._handle, "127.0.0.1", 0)
        self.port = self.server.socket.getsockname()[1]
        self.thread = threading.Thread(target=self.server.serve_forever, daemon=True)
        self.thread.start()

    def _handle(self, ws) -> None:
        self.paths.append(ws.request.path)
        ws.send(json.dumps({"ActiveKeys": [], "ConnectedPositions": ["VestFront", "VestBack"]}))
        for msg in ws:
            self.messages.append(msg)

    def close(self) -> None:
        self.server.shutdown()
        self.thread.join(5)


@pytest.fixture(scope="module")
def synced_trial(tmp_path_factory):
    import pylsl

    tmp = tmp_path_factory.mktemp("sync")
    player = FakePlayer()
    clock = SimulatedClock()
    lsl = LslMarkerTap("sub-98", clock)
    found = pylsl.resolve_byprop("source_id", "nirsflow-sync-sub-98", timeout=10)
    assert found, "the LSL outlet is not visible on loopback"
    inlet = pylsl.StreamInlet(found[0])
    inlet.open_stream(timeout=10)
    assert lsl.outlet.wait_for_consumers(10)
    driver = BHapticsPlayerDriver(f"ws://127.0.0.1:{player.port}/v2/feedbacks")
    suit = SuitTap(driver)
    spec = TrialSpec("98", 98, 1, "haptic", 0.2, 11, session_onset_s=40.0)
    paths = session_paths(tmp, 98)
    paths.beh.mkdir(parents=True)
    step = SimpleNamespace(run=1, key="trial-01")
    tap = Taps(lsl, suit)
    try:
        tap.begin(step, spec, paths)
        run_piloted_trial(spec, config=TrialConfig(facility=TINY, timeout_s=60.0),
                          out=tmp / "trial.mcap", pilot=SyntheticPilot(), tap=tap)
        tap.end(step)
        driver.close()
        received = []
        while len(received) < len(lsl.sent):
            sample, ts = inlet.pull_sample(timeout=5)
            if sample is None:
                break
            received.append((json.loads(sample[0]), ts + inlet.time_correction(timeout=5)))
    finally:
        inlet.close_stream()
        lsl.close()
        player.close()
    return read_trial_log(tmp / "trial.mcap"), received, player, suit.logs[1], paths


def test_lsl_inlet_receives_every_sync_tag_on_the_mcap_clock(synced_trial):
    log, received, _, _, _ = synced_trial
    sync = log.sync
    assert list(sync["event"])[0] == "trial_start" and len(sync) >= 3
    assert "haptic_onset" in set(sync["event"])
    assert [r[0]["event"] for r in received] == list(sync["event"])
    assert [r[0]["detail"] for r in received] == list(sync["detail"])
    lsl_t = np.array([r[1] for r in received])
    mcap_t = np.asarray(sync["t"], float)
    # same clock: every tag's LSL time minus the trial_start's equals the MCAP's within 2 ms
    assert np.abs((lsl_t - lsl_t[0]) - (mcap_t - mcap_t[0])).max() < 2e-3
    assert [r[0]["log_ns"] for r in received] == [int(round(t * 1e9)) for t in mcap_t]


def test_fake_player_gets_the_logs_sector_intensities(synced_trial):
    log, _, player, latency, _ = synced_trial
    assert player.paths == ["/v2/feedbacks"]
    msgs = [json.loads(m) for m in player.messages]
    ticks = msgs[:-1]  # the last one is the stop frame from close()
    felt = np.asarray(log.haptics.intensity, float)
    assert len(ticks) == len(felt)
    assert felt.max() > 0.1  # the passage buzzes
    for msg, row in zip(ticks, felt):
        motors = {(f["Frame"]["position"], d["index"]): d["intensity"]
                  for f in msg["Submit"] for d in f["Frame"]["dotPoints"]}
        for sector, places in X40_MAP.items():
            for place in places:
                assert motors[place] == int(round(100 * row[sector])), (sector, place)
    stop = json.loads(player.messages[-1])
    assert all(d["intensity"] == 0 for f in stop["Submit"] for d in f["Frame"]["dotPoints"])
    assert len(latency.latency_s) == len(felt)


def test_suit_latency_is_logged_and_reported(synced_trial):
    _, _, _, latency, paths = synced_trial
    rows = paths.suit_tsv(1).read_text().splitlines()
    assert rows[0].split("\t")[:2] == ["t_s", "latency_ms"] and len(rows) == len(latency.latency_s) + 1
    p50, p99 = latency.percentile_ms(50), latency.percentile_ms(99)
    print(f"suit query->send latency: p50 {p50:.2f} ms, p99 {p99:.2f} ms (goal < 20 ms)")
    assert 0 < p50 < 20.0


def test_trigger_codes_are_distinct():
    assert len(set(TRIGGER_CODES.values())) == len(TRIGGER_CODES)
    assert 0 not in TRIGGER_CODES.values()
