"""Tests for the session's sync and suit: LSL markers against the MCAP /sync topic, and the
bHaptics Player driver against a fake Player on loopback (issue 15, points 3 and 4)."""

from __future__ import annotations

import json
import threading
from types import SimpleNamespace

import numpy as np
import pytest
from _lsl_recorder import LslRecorder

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


def test_lsl_carries_baselines_rests_and_trials_on_the_session_clock(tmp_path):
    """A whole session on the wall clock (2 short trials): the inlet gets the step tags between the
    trials (instructions, baselines, rests) and every trial's /sync tags, all on one clock: LSL
    time − session time is the same for every tag within 2 ms, where a step tag's session time is
    its onset in session.json and a trial tag's is its MCAP /sync time; and a trial's log time 0
    is its trial_start's LSL time on the wall clock (the pacer's anchor, time.monotonic, the clock
    pylsl.local_clock reads) within 2 ms — the trial's build does not sit between them."""
    import pandas as pd

    from sim.session import WallClock, WallPacer, run_session
    from sim.study import StudyConfig

    config = StudyConfig(
        study={"seed": 5, "participants": 1, "modalities": ["egocentric"], "delays_s": [0.0, 0.2]},
        protocol={"baseline_s": 0.4, "rest_s": 0.4, "end_rest_s": 0.4},
        trial=TrialConfig(facility=TINY, timeout_s=1.0))
    clock = WallClock()
    lsl = LslMarkerTap("sub-97", clock)
    pacers: dict[int, WallPacer] = {}

    def pacer_factory(step, control):
        pacers[step.run] = WallPacer(lambda: control.keep_going(step, 0.0))
        return pacers[step.run]

    try:
        with LslRecorder("nirsflow-sync-sub-97", lsl.outlet, decode=json.loads) as recorder:
            run_session(config, tmp_path / "study", 1,
                        pilot_factory=lambda step, spec: SyntheticPilot(), clock=clock, tap=lsl,
                        practice=False, pacer_factory=pacer_factory)
            correction = recorder.inlet.time_correction(timeout=5)
    finally:
        lsl.close()
    got, received_at = recorder.got, recorder.received_at
    paths = session_paths(tmp_path / "study", 1)
    record_ = json.loads(paths.session_json.read_text())
    steps = {s["key"]: s for s in record_["steps"]}
    events = [g[0]["event"] for g in got]
    assert len(got) == len(lsl.sent) and events == [e for e, _, _ in lsl.sent]
    assert [e for e in events if e.endswith("_start") and e != "trial_start"] == [
        "instructions_start", "baseline_start", "rest_start", "baseline_start", "rest_start"]
    session_t, lsl_t = [], []
    logs = {run: read_trial_log(paths.log(run)) for run in (1, 2)}
    tsv = pd.read_csv(paths.events_tsv, sep="\t")
    seen_in_log = {1: 0, 2: 0}
    for payload, ts in got:
        if payload["event"] in ("instructions_start", "baseline_start", "rest_start"):
            s = steps[payload["detail"]]["onset_s"]  # the step's onset in the session file
        else:
            run = payload["run"]
            sync = logs[run].sync
            k = seen_in_log[run]
            seen_in_log[run] += 1
            assert sync["event"].iloc[k] == payload["event"]
            s = float(sync["t"].iloc[k])  # the MCAP /sync time
            assert payload["log_ns"] == int(round(s * 1e9))
            if payload["event"] == "trial_start":
                onset = float(tsv.loc[tsv["run"] == run, "onset"].iloc[0])
                assert onset == pytest.approx(s, abs=1e-4)  # events.tsv: the same onset
                # log time 0 on the wall clock (the pacer's anchor) is this tag's LSL time
                assert abs(pacers[run].t0 - ts) < 2e-3, (run, pacers[run].t0 - ts)
        session_t.append(s)
        lsl_t.append(ts + correction)
    assert seen_in_log == {run: len(logs[run].sync) for run in (1, 2)}  # every trial tag came
    offset = np.asarray(lsl_t) - np.asarray(session_t)
    # and the stamps are real time: a tag reaches the inlet after its stamp (a log tick may be
    # handled up to one 30 Hz operator tick before its wall deadline: the pacer holds operator
    # ticks), and soon after it
    waited = np.asarray(received_at) - np.asarray(lsl_t)
    print(f"LSL − session clock over {len(got)} tags: spread {1e3 * np.ptp(offset):.3f} ms; "
          f"stamp → inlet {1e3 * waited.min():.1f} … {1e3 * waited.max():.1f} ms")
    assert np.ptp(offset) < 2e-3
    assert waited.min() > -(1 / 30 + 2e-3) and np.median(waited) < 0.1
