"""The operator console in a real browser (issue 15, checks): Debian's headless Chromium driven by
Playwright; a scripted gamepad (``navigator.getGamepads`` replaced by an init script) flies a trial
on the ``small`` facility to the target, paced to the wall clock; security of the console.

The scripted gamepad's sticks are set, tick by tick, from the synthetic operator's command for
what the trial's telemetry shows (a "coach"): the stick positions go through the page's Gamepad
API polling, the WebSocket, the ArduSub mapping, the gain steps and the control link, and only
that path drives the vehicle. Screenshots of both pages go to ``$NIRSFLOW_SCREENSHOTS`` if set
(docs/images/ was made so).
"""

from __future__ import annotations

import json
import os
import shutil
import threading
import time
import urllib.error
import urllib.request
from pathlib import Path

import numpy as np
import pytest

from nirsflow.io.trial_log import read_trial_log
from sim.session import WallPacer, run_piloted_trial
from sim.session.console import ConsolePilot, ConsoleServer, ConsoleState, ConsoleTap
from sim.session.gamepad import pad_from_command
from sim.trial import TrialConfig, TrialSpec

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
pytestmark = pytest.mark.skipif(CHROMIUM is None, reason="Debian's chromium is not installed "
                                "(scripts/bootstrap.sh installs it)")

FLAGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
         "--disable-background-networking", "--disable-component-update", "--disable-sync"]

SCRIPTED_PAD = """
window.__pad = {axes: [0, 0, 0, 0], buttons: new Array(17).fill(false)};
navigator.getGamepads = () => [{
  id: "scripted pad (standard)", index: 0, connected: true, mapping: "standard",
  timestamp: performance.now(), axes: window.__pad.axes.slice(),
  buttons: window.__pad.buttons.map((p) => ({pressed: p, touched: p, value: p ? 1 : 0})),
}];
"""


class CoachedPilot(ConsolePilot):
    """The console's pilot; also runs the trial's synthetic operator to tell the test where to
    put the scripted sticks. Only the console's command is returned to the loop."""

    def __init__(self, state: ConsoleState) -> None:
        super().__init__(state)
        self.coach = None
        self.advice = np.zeros(4)
        self.lock = threading.Lock()
        self.ticks = 0

    def attach_synthetic(self, operator) -> None:
        self.coach = operator

    def see_frame(self, frame) -> None:
        self.coach.see_frame(frame)

    def command(self, t_ns, telemetry, felt):
        advice = self.coach.update(t_ns, telemetry, felt)
        with self.lock:
            self.advice = np.asarray(advice, float)
            self.ticks += 1
        return super().command(t_ns, telemetry, felt)


@pytest.fixture(scope="module")
def browser(tmp_path_factory):
    from playwright.sync_api import sync_playwright

    profile = tmp_path_factory.mktemp("chromium-profile")  # empty --user-data-dir
    with sync_playwright() as pw:
        context = pw.chromium.launch_persistent_context(
            str(profile), executable_path=CHROMIUM, headless=True, args=FLAGS,
            viewport={"width": 800, "height": 600})
        try:
            yield context
        finally:
            context.close()


@pytest.fixture(scope="module")
def flown(browser, tmp_path_factory):
    tmp = tmp_path_factory.mktemp("browser")
    state = ConsoleState("sub-01")
    server = ConsoleServer(state).start()
    try:
        page = browser.new_page()
        page.add_init_script(SCRIPTED_PAD)
        page.goto(server.url("operator"))
        page.wait_for_function("window.__console && window.__console.phase() !== undefined")
        # gain steps: D-pad up twice, 0.5 → 0.75 → 1.0 (edges, not holds)
        for _ in range(2):
            page.evaluate("window.__pad.buttons[12] = true")
            time.sleep(0.15)
            page.evaluate("window.__pad.buttons[12] = false")
            time.sleep(0.15)
        gain = state.gain.gain
        spec = TrialSpec("01", 1, 1, "egocentric", 0.0, 2026)
        cfg = TrialConfig(facility="small", timeout_s=90.0)
        # a 160 × 120 screen: the software renderer of this CPU-only box keeps up at 10 Hz
        cfg = cfg.model_copy(update={"camera": cfg.camera.model_copy(update={"width": 160, "height": 120})})
        pilot = CoachedPilot(state)
        tap = ConsoleTap(state)
        tap.begin(type("S", (), {"run": 1})(), spec, None)
        with state.lock:
            state.status = {"step": "trial-01", "phase": "trial", "trial_type": "egocentric/0.0",
                            "waiting": False, "text": ""}
        out = tmp / "trial.mcap"
        result: dict = {}

        def fly():
            try:
                result["outcome"] = run_piloted_trial(spec, config=cfg, out=out, pilot=pilot,
                                                      pacer=WallPacer(), tap=tap, render=True)
            except BaseException as err:  # noqa: BLE001 — reported below
                result["error"] = err

        flight = threading.Thread(target=fly)
        t0 = time.monotonic()
        frames0 = page.evaluate("window.__console.frames()")
        flight.start()
        exp = browser.new_page()
        exp.goto(server.url("experimenter"))
        shots, commands_sent = {}, 0
        while flight.is_alive():
            with pilot.lock:
                advice = pilot.advice.copy()
            page.evaluate("(a) => { window.__pad.axes = a; }", pad_from_command(advice))
            commands_sent += 1
            if "operator" not in shots and time.monotonic() - t0 > 12:
                shots["operator"] = page.screenshot()
                shots["experimenter"] = exp.screenshot()
            time.sleep(1 / 30)
        wall = time.monotonic() - t0
        frames = page.evaluate("window.__console.frames()") - frames0
        status = exp.evaluate("window.__status")
        flight.join()
        if "error" in result:
            raise result["error"]
        exp.close()
        page.close()
    finally:
        server.close()
    target = os.environ.get("NIRSFLOW_SCREENSHOTS")
    for name, png in shots.items():
        (tmp / f"session-{name}.png").write_bytes(png)
        if target:
            Path(target).mkdir(parents=True, exist_ok=True)
            (Path(target) / f"session-{name}.png").write_bytes(png)
    return dict(outcome=result["outcome"], log=read_trial_log(out), wall=wall, frames=frames,
                gain=gain, status=status, shots=shots, state=state)


def test_scripted_gamepad_flies_the_small_facility_to_the_target(flown):
    outcome, log = flown["outcome"], flown["log"]
    assert flown["gain"] == 1.0
    assert not outcome.aborted and outcome.summary.complete, outcome.summary.one_line()
    assert log.trial["operator"] == {"kind": "human", "input": "CoachedPilot"}
    assert flown["state"].pad_source == "gamepad"
    # paced: the trial took its simulated time on the wall clock (not faster)
    assert flown["wall"] >= outcome.duration_s - 0.5


def test_frames_arrive_at_ten_per_second(flown):
    # every frame the station renders (10 per simulated second) reaches the page; the wall-clock
    # rate is that times the loop's speed, which on a loaded CPU-only box can fall below real time
    # (software GL; 9.8 /s wall at load ~9 with the one-pass screen): reported, asserted per sim second
    sim_s = flown["outcome"].duration_s
    per_sim_s = flown["frames"] / sim_s
    per_wall_s = flown["frames"] / flown["wall"]
    print(f"browser frames: {flown['frames']} in {flown['wall']:.1f} s wall / {sim_s:.1f} s simulated"
          f" = {per_wall_s:.1f} /s wall, {per_sim_s:.1f} per simulated s")
    assert per_sim_s >= 9.5


def test_log_passes_the_synthetic_trials_contract(flown):
    # the checks of tests/test_trial.py::test_trial_completes_and_log_is_complete and
    # test_summary_matches_the_analysis_of_its_own_log, on the browser-flown log
    from nirsflow.behaviour import trial_metrics

    summary, log = flown["outcome"].summary, flown["log"]
    assert not log.truncated
    events = list(log.sync["event"])
    assert events[0] == "trial_start" and events[-1] == "target_reached"
    t = log.state.t
    assert t[0] == pytest.approx(0.0)
    assert np.allclose(np.diff(t), 1 / 90, atol=1e-6)
    assert len(log.command.t) == len(t) == len(log.haptics.t)
    assert t[-1] == pytest.approx(summary.completion_time_s, abs=1e-6)
    m = trial_metrics(log)
    assert m["completion_time_s"] == pytest.approx(summary.completion_time_s, abs=0.02)
    assert m["collision_rate_pct"] == pytest.approx(summary.collision_rate_pct, abs=0.05)
    assert m["rmse_m"] == pytest.approx(summary.rmse_m, rel=0.02)


def test_experimenter_page_shows_the_trial(flown):
    s = flown["status"]
    assert s["participant"] == "sub-01" and s["trial_type"] == "egocentric/0.0"
    assert s["delay_s"] == 0.0 and s["fps"] > 0 and s["input"] == "gamepad"
    assert set(flown["shots"]) == {"operator", "experimenter"}


def test_console_refuses_requests_without_the_token_and_other_origins(browser):
    from websockets.exceptions import InvalidStatus
    from websockets.sync.client import connect

    state = ConsoleState("sub-02")
    with ConsoleServer(state) as server:
        for url in (server.origin + "/operator", server.origin + "/experimenter?token=wrong"):
            with pytest.raises(urllib.error.HTTPError) as err:
                urllib.request.urlopen(url, timeout=5)
            assert err.value.code == 403
        rebound = urllib.request.Request(server.url("operator"), headers={"Host": "evil.example"})
        with pytest.raises(urllib.error.HTTPError) as err:  # DNS rebinding: a foreign Host
            urllib.request.urlopen(rebound, timeout=5)
        assert err.value.code == 403
        assert urllib.request.urlopen(server.url("operator"), timeout=5).status == 200
        ws_url = server.url("ws/experimenter").replace("http://", "ws://")
        with pytest.raises(InvalidStatus) as err:
            connect(ws_url, origin="http://evil.example:8000", open_timeout=5)
        assert err.value.response.status_code == 403
        with pytest.raises(InvalidStatus):
            connect(server.origin.replace("http://", "ws://") + "/ws/operator", origin=server.origin,
                    open_timeout=5)
        with connect(ws_url, origin=server.origin, open_timeout=5) as ws:  # the page's own origin
            assert json.loads(ws.recv(timeout=5))["participant"] == "sub-02"
        # a page of another origin in the browser cannot open the console's socket
        page = browser.new_page()
        page.set_content("<p>other origin</p>")
        opened = page.evaluate("""(url) => new Promise((done) => {
            const ws = new WebSocket(url);
            ws.onopen = () => done("open"); ws.onerror = () => done("refused");
        })""", ws_url)
        page.close()
        assert opened == "refused"
