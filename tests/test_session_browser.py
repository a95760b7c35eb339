"""The operator console in a real browser (issue 15, checks): Debian's headless Chromium driven by
Playwright; a scripted gamepad (``navigator.getGamepads`` replaced by an init script) flies a trial
on the ``small`` facility to the target, paced to the wall clock; security of the console.

The scripted gamepad's sticks are set, tick by tick, from the synthetic operator's command for
what the trial's telemetry shows (a "coach"): the stick positions go through the page's Gamepad
API polling, the WebSocket, the ArduSub mapping, the gain steps and the control link, and only
that path drives the vehicle. Screenshots of both pages go to ``$NIRSFLOW_SCREENSHOTS`` if set
(docs/images/ was made so).

Two flights: an egocentric trial flown to the target (the ROV camera on the operator page), and a
short exocentric one (6 simulated seconds, to its timeout) whose page must show the DAVS view of
the map with the golden-yellow box, and nothing of the ROV camera.

Frame rate: an init script records the arrival time (``performance.now()``) of every binary
WebSocket message, i.e. every JPEG frame, on the operator page. The rate is measured over the
steady window from the first frame to the last — not from the page load or the trial's build —
as the inverse slope of a least-squares line of arrival time against frame number (the jitter
of single frames averages out; a loop that falls behind the wall clock shows as a steeper line).
"""

from __future__ import annotations

import base64
import io
import itertools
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

from nirsflow.io.trial_log import iter_trial_images, read_trial_log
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

FRAME_RECORDER = """
// every binary message of the page's WebSockets (a JPEG frame): its arrival time, and the bytes
// when window.__frameLog.keep is set (the page's own handlers still run: this only listens)
window.__frameLog = {t: [], blobs: [], keep: false};
(() => {
  const Native = window.WebSocket;
  window.WebSocket = class extends Native {
    constructor(...args) {
      super(...args);
      this.addEventListener("message", (ev) => {
        if (typeof ev.data === "string") return;
        window.__frameLog.t.push(performance.now());
        if (window.__frameLog.keep) window.__frameLog.blobs.push(ev.data);
      });
    }
  };
})();
"""

KEPT_FRAMES = """async () => Promise.all(window.__frameLog.blobs.map(async (b) => {
  const a = new Uint8Array(await b.arrayBuffer());
  let s = ""; for (let i = 0; i < a.length; i += 8192) s += String.fromCharCode(...a.subarray(i, i + 8192));
  return btoa(s);
}))"""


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


def _small_screens(cfg: TrialConfig) -> TrialConfig:
    # a 160 × 120 ROV camera: the software renderer of this CPU-only box keeps up at 10 Hz
    return cfg.model_copy(update={"camera": cfg.camera.model_copy(update={"width": 160, "height": 120})})


def _fly(browser, tmp: Path, spec: TrialSpec, cfg: TrialConfig, *, keep_frames: bool,
         shot_after_s: float, shot_names: dict[str, str], gain_steps: int = 0) -> dict:
    """Fly ``spec`` from the operator page of a real browser with the scripted gamepad."""
    state = ConsoleState("sub-01")
    server = ConsoleServer(state).start()
    try:
        page = browser.new_page()
        page.add_init_script(SCRIPTED_PAD)
        page.add_init_script(FRAME_RECORDER)
        page.goto(server.url("operator"))
        page.wait_for_function("window.__console && window.__console.phase() !== undefined")
        page.evaluate(f"window.__frameLog.keep = {'true' if keep_frames else 'false'}")
        # gain steps: D-pad up (standard button 12), edges, not holds
        for _ in range(gain_steps):
            page.evaluate("window.__pad.buttons[12] = true")
            time.sleep(0.15)
            page.evaluate("window.__pad.buttons[12] = false")
            time.sleep(0.15)
        gain = state.gain.gain
        pilot = CoachedPilot(state)
        tap = ConsoleTap(state)
        tap.begin(type("S", (), {"run": spec.run})(), spec, None)
        with state.lock:
            state.status = {"step": f"trial-{spec.run:02d}", "phase": "trial",
                            "trial_type": f"{spec.modality}/{spec.delay_s:.1f}", "waiting": False, "text": ""}
        out = tmp / "trial.mcap"
        result: dict = {}
        pacer = WallPacer()

        def fly():
            try:
                result["outcome"] = run_piloted_trial(spec, config=cfg, out=out, pilot=pilot,
                                                      pacer=pacer, tap=tap, render=True)
            except BaseException as err:  # noqa: BLE001 — reported below
                result["error"] = err

        flight = threading.Thread(target=fly)
        t0 = time.monotonic()
        flight.start()
        exp = browser.new_page()
        exp.goto(server.url("experimenter"))
        shots, shown = {}, None
        while flight.is_alive():
            with pilot.lock:
                advice = pilot.advice.copy()
            page.evaluate("(a) => { window.__pad.axes = a; }", pad_from_command(advice))
            if not shots and time.monotonic() - t0 > shot_after_s:
                shots[shot_names["operator"]] = page.screenshot()
                if "experimenter" in shot_names:
                    shots[shot_names["experimenter"]] = exp.screenshot()
                # what the page shows (a frame just being swapped in has no size yet: the next one)
                shown = page.wait_for_function("""() => { const i = document.getElementById("screen");
                    return i.complete && i.naturalWidth > 0 && {w: i.naturalWidth, h: i.naturalHeight,
                        visible: getComputedStyle(i).visibility, text: document.body.innerText}; }""",
                                               timeout=5000).json_value()
            time.sleep(1 / 30)
        wall = time.monotonic() - t0
        arrivals = np.asarray(page.evaluate("window.__frameLog.t"), float) / 1e3  # s
        frames = page.evaluate("window.__console.frames()")
        kept = [base64.b64decode(x) for x in page.evaluate(KEPT_FRAMES)] if keep_frames else []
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
    return dict(outcome=result["outcome"], log=read_trial_log(out), out=out, wall=wall, frames=frames,
                arrivals=arrivals, kept=kept, gain=gain, status=status, shots=shots, shown=shown,
                state=state, late_s=pacer.late_s)


def steady_rate(arrivals: np.ndarray) -> float:
    """Frames per wall second over the first-to-last frame window: 1 / the least-squares slope of
    arrival time against frame number."""
    n = np.arange(arrivals.size)
    slope = np.polyfit(n, arrivals - arrivals[0], 1)[0]
    return float(1.0 / slope)


@pytest.fixture(scope="module")
def flown(browser, tmp_path_factory):
    spec = TrialSpec("01", 1, 1, "egocentric", 0.0, 2026)
    cfg = _small_screens(TrialConfig(facility="small", timeout_s=90.0))
    return _fly(browser, tmp_path_factory.mktemp("browser"), spec, cfg, keep_frames=False,
                shot_after_s=12.0, shot_names={"operator": "operator", "experimenter": "experimenter"},
                gain_steps=2)  # 0.5 → 0.75 → 1.0


@pytest.fixture(scope="module")
def flown_exo(browser, tmp_path_factory):
    spec = TrialSpec("01", 1, 2, "exocentric", 0.0, 2026)
    cfg = _small_screens(TrialConfig(facility="small", timeout_s=6.0))
    return _fly(browser, tmp_path_factory.mktemp("browser-exo"), spec, cfg, keep_frames=True,
                shot_after_s=3.0, shot_names={"operator": "operator-exocentric"}, gain_steps=2)


def test_scripted_gamepad_flies_the_small_facility_to_the_target(flown):
    outcome, log = flown["outcome"], flown["log"]
    assert flown["gain"] == 1.0
    assert not outcome.aborted and outcome.summary.complete, outcome.summary.one_line()
    assert log.trial["operator"] == {"kind": "human", "input": "CoachedPilot"}
    assert flown["state"].pad_source == "gamepad"
    # paced: the trial took its simulated time on the wall clock (not faster)
    assert flown["wall"] >= outcome.duration_s - 0.5


def test_frames_arrive_at_ten_per_second(flown):
    # every frame the station renders (10 per simulated second) reaches the page, and the pacer holds
    # the loop to absolute wall-clock deadlines (sim.session.trial_loop.WallPacer), so over the steady
    # window the page gets 10 frames per wall second: asserted at one decimal (≥ 9.95 /s), the
    # station's rate being also the ceiling
    sim_s = flown["outcome"].duration_s
    arrivals = flown["arrivals"]
    rate = steady_rate(arrivals)
    span = arrivals[-1] - arrivals[0]
    gaps = np.diff(arrivals)
    worst = np.argsort(gaps)[::-1][:3]
    print(f"browser frames (egocentric): {arrivals.size} frames, first to last {span:.2f} s wall, "
          f"{sim_s:.1f} s simulated: {rate:.3f} frames per wall s (fit), "
          f"{(arrivals.size - 1) / span:.3f} (count/span); pacer's worst lag {1e3 * flown['late_s']:.0f} ms;"
          f" longest gaps " + ", ".join(f"{1e3 * gaps[i]:.0f} ms after frame {i}" for i in worst)
          + f"; median interval {1e3 * np.median(gaps):.2f} ms, quartiles "
          f"{1e3 * np.percentile(gaps, 25):.1f}/{1e3 * np.percentile(gaps, 75):.1f} ms")
    assert arrivals.size == flown["frames"]
    sent = flown["state"].frame_seq  # the frames the station set on the console
    assert sent >= 10 * sim_s - 1  # one at each 0.1 s of the trial, from 0
    # the server sends the newest frame (a live view never queues stale ones), so a frame is lost
    # only when the next one was set before it went out: when the loop ran ≥ 0.1 s behind the wall
    # clock and caught up with back-to-back ticks (a loaded CI machine); otherwise every one arrives
    if flown["late_s"] < 0.1:
        assert arrivals.size == sent
    else:
        assert arrivals.size >= sent - max(1, round(0.01 * sent))
    assert rate >= 9.95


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
    # the operator page showed the ROV camera (160 × 120 here) and no experimenter's figures
    shown = flown["shown"]
    assert (shown["w"], shown["h"], shown["visible"]) == (160, 120, "visible")
    assert not any(word in shown["text"].lower() for word in ("fps", "delay", "egocentric", "frame"))


# --- the exocentric condition: the DAVS view of the map with the golden-yellow box -------------

def _rgb(jpeg: bytes) -> np.ndarray:
    from PIL import Image

    return np.asarray(Image.open(io.BytesIO(jpeg)).convert("RGB")).astype(int)


def _golden_yellow(img: np.ndarray) -> np.ndarray:
    """Pixels of the wireframe's colour, (255, 214, 0), as a 1-px line keeps it through JPEG's
    chroma smoothing: red and green high, blue low. The map's water and walls are grey-blue."""
    r, g, b = img[..., 0], img[..., 1], img[..., 2]
    return (r > 150) & (g > 110) & (b < 110) & (r - b > 90)


def _quat_matrix(q) -> np.ndarray:
    x, y, z, w = np.asarray(q, float) / np.linalg.norm(q)
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                     [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                     [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])


def _box_in_screen(log, t: float, size: tuple[int, int], hfov_deg: float) -> np.ndarray:
    """Pixel (u, v) of the vehicle box's 8 corners at log time t, from the logged state and DAVS
    pose alone: a pinhole camera looking along its body x (y left, z up), written out here."""
    st, vp = log.state, log.viewpoint
    i, j = int(np.argmin(np.abs(st.t - t))), int(np.argmin(np.abs(vp.t - t)))
    assert abs(st.t[i] - t) < 1e-6 and abs(vp.t[j] - t) < 1e-6
    half = 0.5 * np.asarray(log.trial["config"]["vehicle"]["hull_size"], float)
    corners = st.position[i] + np.array(list(itertools.product(*[(-h, h) for h in half]))) @ \
        _quat_matrix(st.orientation[i]).T
    rel = (corners - vp.position[j]) @ _quat_matrix(vp.orientation[j])  # camera body frame
    assert (rel[:, 0] > 0.1).all()  # the whole box in front of the camera
    w, h = size
    f = (w / 2) / np.tan(np.radians(hfov_deg) / 2)
    return np.stack([w / 2 - f * rel[:, 1] / rel[:, 0], h / 2 - f * rel[:, 2] / rel[:, 0]], axis=1)


def test_exocentric_page_streams_the_davs_view_and_not_the_rov_camera(flown_exo):
    outcome, log = flown_exo["outcome"], flown_exo["log"]
    assert not outcome.aborted and outcome.summary.timed_out  # 6 s flown, to the timeout
    assert log.trial["modality"] == "exocentric"
    assert "/camera/exo/image" in log.trial["station"]["topics"]
    exo = {jpeg: t for topic, t, jpeg in iter_trial_images(flown_exo["out"], ("/camera/exo/image",))}
    ego = {jpeg for _, _, jpeg in iter_trial_images(flown_exo["out"], ("/camera/ego/image",))}
    kept = flown_exo["kept"]
    assert len(kept) == len(exo) >= 10 * outcome.duration_s  # every DAVS frame (at 0, 0.1, … 5.9 s)
    # every frame the page got is a DAVS screen of the log, none is the ROV camera's
    assert all(f in exo for f in kept) and not any(f in ego for f in kept)
    shown = flown_exo["shown"]
    size = tuple(log.trial["config"]["exocentric_camera"]["screen_size"])
    assert (shown["w"], shown["h"], shown["visible"]) == (*size, "visible") and size != (160, 120)
    assert not any(word in shown["text"].lower() for word in ("fps", "delay", "exocentric", "frame"))
    arrivals = flown_exo["arrivals"]
    rate = steady_rate(arrivals)
    gaps = np.diff(arrivals)
    print(f"browser frames (exocentric): {arrivals.size} frames, first to last "
          f"{arrivals[-1] - arrivals[0]:.2f} s wall: {rate:.3f} frames per wall s (fit); median interval "
          f"{1e3 * np.median(gaps):.2f} ms, longest {1e3 * gaps.max():.0f} ms")
    # 60 frames: one late frame near the end moves the fit by ~1 %; the issue's ≥ 10 /s check is
    # the 45-s egocentric flight's (test_frames_arrive_at_ten_per_second); here: real time, ± 5 %
    assert rate >= 9.5


def test_exocentric_frames_show_the_golden_yellow_box_where_the_vehicle_is(flown_exo):
    log = flown_exo["log"]
    cam = log.trial["config"]["exocentric_camera"]
    size = tuple(cam["screen_size"])
    exo = {jpeg: t for _, t, jpeg in iter_trial_images(flown_exo["out"], ("/camera/exo/image",))}
    ego = {t: jpeg for _, t, jpeg in iter_trial_images(flown_exo["out"], ("/camera/ego/image",))}
    counts = []
    for frame in flown_exo["kept"]:
        t_ns = exo[frame]
        img = _rgb(frame)
        assert img.shape == (size[1], size[0], 3)
        v, u = np.nonzero(_golden_yellow(img))
        box = _box_in_screen(log, t_ns / 1e9, size, cam["hfov_deg"])
        lo, hi = box.min(axis=0) - 4, box.max(axis=0) + 4  # the box's outline, ± 4 px
        near = (u >= lo[0]) & (u <= hi[0]) & (v >= lo[1]) & (v <= hi[1])
        assert u.size >= 10, t_ns
        assert near.mean() >= 0.95, (t_ns, near.mean())
        counts.append(u.size)
        # the ROV camera's frame of the same moment has no such colour: the check can fail
        assert _golden_yellow(_rgb(ego[t_ns])).sum() <= 2
    print(f"exocentric frames: {len(counts)}, golden-yellow pixels per frame {min(counts)}–{max(counts)},"
          f" all within 4 px of the vehicle box's projection")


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
