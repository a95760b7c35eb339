"""Tests for sim.trial: the closed loop on the small facility, its log, its seeds, its delays."""

from __future__ import annotations

import numpy as np
import pytest

from nirsflow.errors import UserError
from nirsflow.io.trial_log import read_trial_log
from sim.link import LinkConfig
from sim.trial import TrialConfig, TrialSpec, run_trial
from sim.world import FacilityConfig, SectionConfig

# a 14 m facility with a pipe run, a turn, a narrow passage (0.3 m margins) and crossing pipes
TINY = FacilityConfig(
    name="tiny",
    sections=(
        SectionConfig(kind="corridor", length=6.0, obstacles=("pipe_run",), turn="left"),
        SectionConfig(kind="narrow", length=3.0, clearance=0.3),
        SectionConfig(
            kind="corridor", length=5.0, width=1.8, height=1.8, clearance=0.45,
            obstacles=("crossing_pipes",),
        ),
    ),
)
SMALL = TrialConfig(facility=TINY, timeout_s=120.0)


def _spec(modality="egocentric", delay=0.0, index=1, run=1, seed=7, onset=0.0):
    return TrialSpec(
        participant=f"{index:02d}", participant_index=index, run=run, modality=modality,
        delay_s=delay, study_seed=seed, session_onset_s=onset,
    )


@pytest.fixture(scope="module")
def haptic_trial(tmp_path_factory):
    """One haptic trial at 0.5 s delay on the tiny facility, with a session onset."""
    out = tmp_path_factory.mktemp("trial") / "haptic.mcap"
    summary = run_trial(_spec("haptic", 0.5, onset=12.5), config=SMALL, out=out)
    return summary, read_trial_log(out), out


def test_trial_completes_and_log_is_complete(haptic_trial):
    summary, log, _ = haptic_trial
    assert summary.complete and not summary.timed_out
    assert 10.0 < summary.completion_time_s < 120.0
    assert not log.truncated
    events = [e for e in log.sync["event"]]
    assert events[0] == "trial_start" and events[-1] == "target_reached"
    # 90 Hz state, command and haptics; log time = session onset + simulation time
    t = log.state.t
    assert t[0] == pytest.approx(12.5)
    assert np.allclose(np.diff(t), 1 / 90, atol=1e-6)
    assert len(log.command.t) == len(t) == len(log.haptics.t)
    assert t[-1] - 12.5 == pytest.approx(summary.completion_time_s, abs=1e-6)
    meta = log.trial
    assert meta["modality"] == "haptic" and meta["delay"] == 0.5
    assert meta["delay_split"]["control"] == pytest.approx(0.25)
    assert meta["delay_split"]["telemetry"] == pytest.approx(0.25)
    assert meta["seeds"]["trial"] == [7, 1, 1]


def test_summary_matches_the_analysis_of_its_own_log(haptic_trial):
    # nirsflow.behaviour is an independent implementation of the paper's metrics
    from nirsflow.behaviour import trial_metrics

    summary, log, _ = haptic_trial
    m = trial_metrics(log)
    assert m["completion_time_s"] == pytest.approx(summary.completion_time_s, abs=0.02)
    assert m["collision_rate_pct"] == pytest.approx(summary.collision_rate_pct, abs=0.05)
    assert m["rmse_m"] == pytest.approx(summary.rmse_m, rel=0.02)


def test_applied_command_is_the_issued_one_one_control_delay_earlier(haptic_trial):
    _, log, _ = haptic_trial
    t = np.round((log.command.t - 12.5) * 1e9).astype(np.int64)
    issued, applied = log.command.issued, log.command.applied  # (n, 4)
    delay_ns = 250_000_000
    # issued changes only at operator ticks (30 Hz), all of which are log ticks
    idx = np.searchsorted(t, t - delay_ns, side="right") - 1
    late = t >= delay_ns
    np.testing.assert_array_equal(applied[late], issued[idx[late]])
    assert np.all(applied[~late] == 0.0)
    assert np.any(issued != 0)


def test_haptic_cues_are_felt_one_telemetry_delay_late(haptic_trial):
    _, log, _ = haptic_trial
    onsets = log.sync[log.sync["event"] == "haptic_onset"]
    assert len(onsets) > 0
    # the first cue is felt 0.25 s after the vehicle's clearance fell below d_thresh,
    # at the suit's next 90 Hz refresh
    d_thresh = SMALL.haptics.d_thresh
    clearance = np.asarray(log.haptics.clearance, float)
    first_close = log.haptics.t[np.flatnonzero(np.nanmin(clearance, axis=1) < d_thresh)[0]]
    lag = float(onsets["t"].iloc[0]) - first_close
    assert 0.25 - 1e-6 <= lag < 0.25 + 1 / 90


def test_same_seed_same_bytes(tmp_path):
    cfg = TrialConfig(facility="small", timeout_s=8.0)  # the shipped small preset
    a, b = tmp_path / "a.mcap", tmp_path / "b.mcap"
    run_trial(_spec("exocentric", 0.2), config=cfg, out=a)
    run_trial(_spec("exocentric", 0.2), config=cfg, out=b)
    assert a.read_bytes() == b.read_bytes()
    c = tmp_path / "c.mcap"
    run_trial(_spec("exocentric", 0.2, run=2), config=cfg, out=c)
    assert c.read_bytes() != a.read_bytes()
    la, lc = read_trial_log(a), read_trial_log(c)
    assert la.trial["person_traits"] == lc.trial["person_traits"]  # same participant, same person
    assert la.trial["traits"] != lc.trial["traits"]  # ... at another point of the session (practice)
    assert len(la.viewpoint.t) == pytest.approx(8 * 10, abs=3)  # 10 Hz viewpoint


def test_timeout_is_flagged(tmp_path):
    cfg = SMALL.model_copy(update={"timeout_s": 3.0})
    out = tmp_path / "t.mcap"
    s = run_trial(_spec(), config=cfg, out=out)
    assert s.timed_out and not s.complete and s.completion_time_s is None
    assert s.duration_s == pytest.approx(3.0)
    log = read_trial_log(out)
    assert list(log.sync["event"])[-1] == "timeout"


def test_delay_split_each(tmp_path):
    cfg = SMALL.model_copy(update={"timeout_s": 2.0, "link": LinkConfig(split="each")})
    out = tmp_path / "e.mcap"
    run_trial(_spec(delay=0.5), config=cfg, out=out)
    split = read_trial_log(out).trial["delay_split"]
    assert split["mode"] == "each" and split["control"] == split["telemetry"] == 0.5


def test_bad_spec_is_a_user_error(tmp_path):
    with pytest.raises(UserError):
        run_trial(_spec(modality="telepathic"), config=SMALL, out=tmp_path / "x.mcap")
    with pytest.raises(UserError):
        run_trial(_spec(delay=-1.0), config=SMALL, out=tmp_path / "x.mcap")
    assert not (tmp_path / "x.mcap").exists()


def test_rates_must_divide_physics_rate():
    with pytest.raises(ValueError):
        TrialConfig(physics_hz=400, log_hz=90)


# --- behaviour sanity (issue 5, point 8): not calibration ------------------------------

SEEDS = (11, 12, 13)


@pytest.fixture(scope="module")
def sanity_runs(tmp_path_factory):
    root = tmp_path_factory.mktemp("sanity")
    out = {"root": root}
    for modality, delay in (("egocentric", 0.0), ("egocentric", 1.0), ("haptic", 0.0)):
        out[modality, delay] = [
            run_trial(_spec(modality, delay, index=i, seed=s), config=SMALL, out=root / f"{modality}{delay}{s}.mcap")
            for i, s in enumerate(SEEDS, start=1)
        ]
    return out


def test_large_delay_costs_the_egocentric_operator(sanity_runs):
    fast, slow = sanity_runs["egocentric", 0.0], sanity_runs["egocentric", 1.0]
    t0 = np.mean([s.duration_s for s in fast])
    t1 = np.mean([s.duration_s for s in slow])
    c0 = np.mean([s.collision_rate_pct for s in fast])
    c1 = np.mean([s.collision_rate_pct for s in slow])
    assert t1 > t0 or c1 > c0
    assert all(s.complete for s in fast)


def _near_wall_clearance(path) -> float:
    """5th percentile of the logged minimum clearance over the trial, m."""
    return float(np.percentile(np.asarray(read_trial_log(path).state.min_clearance, float), 5))


def test_haptic_operator_keeps_more_clearance(sanity_runs):
    """Near the walls, where the suit speaks, the haptic operator stays farther off them.

    The display is silent beyond d_thresh = 0.5 m, so the clearance it can change
    is the one kept in passages and at obstacles: the 5th percentile of the
    trial's minimum clearance (the mean over a trial is dominated by open
    water, where both modalities fly the same).
    """
    root = sanity_runs["root"]
    ego = np.mean([_near_wall_clearance(root / f"egocentric0.0{s}.mcap") for s in SEEDS])
    hap = np.mean([_near_wall_clearance(root / f"haptic0.0{s}.mcap") for s in SEEDS])
    assert hap > ego


def test_trial_loop_flies_another_operator_with_pacer_marks_and_tap(tmp_path):
    """The public hook (sim.trial.TrialLoop): the operator a person's input replaces, a pacer that
    aborts at 1 s, protocol marks, and a tap that sees every tag the log gets, at the log's times."""
    from sim.trial import TrialLoop

    class Still:  # gives a fixed command; records what it is given
        def __init__(self):
            self.ticks = []

        def update(self, t_ns, telemetry, intensity=None):
            self.ticks.append(t_ns)
            return np.array([0.25, 0.0, 0.0, 0.0])

        def see_frame(self, frame):
            return None

    class Tap:
        def __init__(self):
            self.syncs, self.haptics_n = [], 0

        def sync(self, log_ns, event, detail):
            self.syncs.append((log_ns, event))

        def image(self, log_ns, camera, jpeg):
            return None

        def haptics(self, log_ns, felt, t_query):
            self.haptics_n += 1

    out = tmp_path / "hooked.mcap"
    loop = TrialLoop(_spec("haptic", 0.3, onset=4.0), config=SMALL)
    assert loop.synthetic_operator is not None
    pilot, tap = Still(), Tap()
    loop.fly_with(pilot, meta={"kind": "human", "input": "Still"})
    run = loop.run(out, pacer=lambda t_ns: t_ns < 1_000_000_000, tap=tap,
                   marks=lambda t_ns: [("note", "half way")] if t_ns == 500_000_000 else [])
    assert run.aborted and run.duration_s == pytest.approx(1.0)
    log = read_trial_log(out)
    assert log.trial["operator"] == {"kind": "human", "input": "Still"}
    # the operator ticked at 30 Hz over [0, 1) s; its command is what the log says it issued
    assert pilot.ticks == [i * 10**9 // 30 for i in range(30)]
    assert np.allclose(log.command.issued, [0.25, 0.0, 0.0, 0.0])
    events = list(log.sync["event"])
    assert events[0] == "trial_start" and events[-1] == "trial_aborted"
    assert not {"target_reached", "timeout"} & set(events)
    assert log.sync.query("event == 'note'")["t"].tolist() == pytest.approx([4.5])
    assert log.sync["t"].iloc[-1] == pytest.approx(5.0)
    assert [e for _, e in tap.syncs] == events
    assert np.allclose(np.array([t for t, _ in tap.syncs]) / 1e9, log.sync["t"])
    assert tap.haptics_n == len(log.haptics.t)
