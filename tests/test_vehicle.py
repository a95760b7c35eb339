"""Tests of sim.vehicle against closed-form solutions of Fossen's model.

The references are solved here, independently of the simulator's code:
steady speeds from the damping quadratic (np.roots), initial acceleration
from Newton with the added mass, the roll period from the restoring
stiffness, the thrust from the T200 polynomial (np.polyval).
"""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest

from sim.vehicle import Vehicle, VehicleConfig
from sim.vehicle.thrusters import DIRECTIONS, allocation_matrix
from sim.world import build_facility, preset

CFG = VehicleConfig()
NEUTRAL = VehicleConfig(displaced_volume=CFG.mass / CFG.water_density)


def _thrust_ref(inputs: np.ndarray) -> np.ndarray:
    c9, c7, c5, c3, c1 = CFG.thrust_curve
    return np.polyval([c9, 0, c7, 0, c5, 0, c3, 0, c1, 0], inputs)


def _steady(lin: float, quad: float, force: float) -> float:
    roots = np.roots([quad, lin, -force]) if quad else np.array([force / lin])
    return float(roots[np.isreal(roots) & (roots.real > 0)].real[0])


def _run(vehicle: Vehicle, command, seconds: float) -> None:
    ticks = int(round(seconds * 90))
    for _ in range(ticks):
        vehicle.step(command, vehicle.config.physics_hz // 90)


@pytest.mark.parametrize("yaw_mode", ["rate", "manual"])
@pytest.mark.parametrize(("axis", "command"), [(0, [0.6, 0, 0, 0]), (1, [0, 0.5, 0, 0])])
def test_constant_thrust_reaches_analytic_steady_speed(axis, command, yaw_mode):
    v = Vehicle(None, NEUTRAL.model_copy(update={"yaw_mode": yaw_mode}))
    force = float(_thrust_ref(v.thruster_inputs(command)) @ DIRECTIONS[:, axis])
    expected = _steady(CFG.linear_damping[axis], CFG.quadratic_damping[axis], force)
    _run(v, command, 12.0)
    s = v.state()
    assert s.body_velocity[axis] == pytest.approx(expected, rel=2e-3)
    assert abs(s.body_velocity[5]) < 1e-3  # no spurious yaw


def test_initial_acceleration_includes_added_mass():
    v = Vehicle(None, NEUTRAL)
    command = [0.8, 0, 0, 0]
    force = float(_thrust_ref(v.thruster_inputs(command)) @ DIRECTIONS[:, 0])
    v.step(command, 1)
    accel = v.state().body_velocity[0] / v.dt
    assert accel == pytest.approx(force / (CFG.mass + CFG.added_mass[0]), rel=1e-6)
    assert accel < 0.8 * force / CFG.mass  # MuJoCo alone would give F/m


@pytest.mark.parametrize("net_buoyancy", [2.0, None])
def test_released_vehicle_reaches_buoyancy_terminal_velocity(net_buoyancy):
    if net_buoyancy is None:  # the identified vehicle: 0.98 N heavy
        cfg = VehicleConfig(stabilize=False)
    else:
        volume = (CFG.mass * CFG.gravity + net_buoyancy) / (CFG.water_density * CFG.gravity)
        cfg = VehicleConfig(displaced_volume=volume, stabilize=False)
    net = cfg.water_density * cfg.gravity * cfg.displaced_volume - cfg.mass * cfg.gravity
    expected = math.copysign(_steady(CFG.linear_damping[2], CFG.quadratic_damping[2], abs(net)), net)
    v = Vehicle(None, cfg)
    _run(v, [0, 0, 0, 0], 10.0)
    s = v.state()
    assert s.linear_velocity[2] == pytest.approx(expected, rel=1e-3)
    np.testing.assert_allclose(s.orientation, [0, 0, 0, 1], atol=1e-9)


def _tilt(v: Vehicle, roll: float = 0.0, pitch: float = 0.0) -> None:
    q = np.zeros(4)
    mujoco.mju_euler2Quat(q, np.array([roll, pitch, 0.0]), "xyz")
    v.data.qpos[3:7] = q
    mujoco.mj_forward(v.model, v.data)


def _roll_pitch(v: Vehicle) -> tuple[float, float]:
    rot = v.state().rotation()
    return math.atan2(rot[2, 1], rot[2, 2]), -math.asin(rot[2, 0])


def test_attitude_returns_level_by_restoring_moment():
    v = Vehicle(None, NEUTRAL.model_copy(update={"stabilize": False}))
    _tilt(v, pitch=0.3)
    _run(v, [0, 0, 0, 0], 12.0)
    assert abs(_roll_pitch(v)[1]) < 5e-3


def test_roll_period_matches_restoring_stiffness():
    cfg = NEUTRAL.model_copy(update={"stabilize": False})
    v = Vehicle(None, cfg)
    _tilt(v, roll=0.03)
    buoyancy = cfg.water_density * cfg.gravity * cfg.displaced_volume
    omega = math.sqrt(buoyancy * cfg.center_of_buoyancy[2] / (cfg.inertia[0] + cfg.added_mass[0 + 3]))
    rolls, times = [], []
    for _ in range(8 * 90):
        v.step([0, 0, 0, 0], 4)
        rolls.append(_roll_pitch(v)[0])
        times.append(v.time)
    rolls, times = np.array(rolls), np.array(times)
    down = np.nonzero((rolls[:-1] > 0) & (rolls[1:] <= 0))[0]
    t_cross = times[down] - rolls[down] * (times[down + 1] - times[down]) / (rolls[down + 1] - rolls[down])
    period = np.diff(t_cross).mean()
    assert period == pytest.approx(2 * math.pi / omega, rel=1e-2)


def test_stabilize_holds_level_in_full_surge():
    v = Vehicle(None, NEUTRAL)
    _run(v, [1, 0, 0, 0], 5.0)
    roll, pitch = _roll_pitch(v)
    assert abs(roll) < 0.01 and abs(pitch) < 0.03


def test_surge_mix_cancels_pitch_moment():
    v = Vehicle(None)
    inputs = v.thruster_inputs([1.0, 0, 0, 0])
    assert np.abs(inputs).max() <= 1.0
    wrench = allocation_matrix() @ _thrust_ref(inputs)
    np.testing.assert_allclose(wrench[[1, 2, 3, 4, 5]], 0.0, atol=1e-6)
    assert wrench[0] > 0


def test_frames_and_reset():
    v = Vehicle(None, NEUTRAL)
    v.reset([1.0, 2.0, 3.0], math.pi / 2)
    s = v.state()
    assert s.time == 0.0 and s.yaw == pytest.approx(math.pi / 2)
    np.testing.assert_allclose(s.position, [1, 2, 3])
    _run(v, [0.5, 0, 0, 0.0], 3.0)
    s = v.state()
    assert s.linear_velocity[1] > 0.3 and abs(s.linear_velocity[0]) < 1e-3  # forward = +y
    assert np.linalg.norm(s.orientation) == pytest.approx(1.0)
    assert v.time == pytest.approx(3.0)
    _run(v, [0, 0, 0, 0.5], 2.0)
    s = v.state()
    assert s.angular_velocity[2] > 0.1  # positive yaw command turns left (counter-clockwise)
    np.testing.assert_allclose(s.angular_velocity, s.rotation() @ s.body_velocity[3:], atol=1e-12)


def test_wall_contact_is_a_collision_and_stops_the_vehicle():
    fac = build_facility(preset("small"), seed=3)
    v = Vehicle(fac, physics_hz=360)
    v.reset(fac.route.start_position, fac.route.start_yaw)
    assert not v.state().in_collision
    touched = []
    for _ in range(6 * 90):
        v.step([0, 1, 0, 0], 4)  # sway left into the corridor wall
        touched.append(v.state().in_collision)
    assert any(touched)
    wall_y = fac.route.start_position[1] + 1.0  # corridor of the small preset: 2 m wide
    assert v.state().position[1] + CFG.hull_size[1] / 2 < wall_y + 0.02


def test_physics_rate_override_is_validated():
    assert Vehicle(None, physics_hz=500).dt == pytest.approx(1 / 500)
    with pytest.raises(ValueError):
        Vehicle(None, physics_hz=50)


def test_centerline_follower_clears_the_narrow_passage():
    # a simple PD pilot on the centerline through the 1.175 m passage (0.3 m each side)
    fac = build_facility(preset("small"), seed=3)
    route = fac.route
    v = Vehicle(fac)
    start_s = 15.0  # in the room, 2 m before the narrow section (17–20 m)
    t = route.tangent_at([start_s])[0]
    v.reset(route.point_at([start_s])[0], math.atan2(t[1], t[0]))
    contacts, s = [], start_s
    while s < 21.5 and v.time < 40.0:
        st = v.state()
        _, arc = route.closest(st.position[None])
        s = float(arc[0])
        ahead = route.point_at([s + 0.8])[0]
        err_w = ahead - st.position
        yaw_err = (math.atan2(err_w[1], err_w[0]) - st.yaw + math.pi) % (2 * math.pi) - math.pi
        err_b = st.rotation().T @ (route.point_at([s])[0] - st.position)
        nu = st.body_velocity
        cmd = np.clip([0.35, 3.0 * err_b[1] - 1.5 * nu[1], 3.0 * err_b[2] - 1.5 * nu[2],
                       1.5 * yaw_err - 0.3 * nu[5]], -1, 1)
        v.step(cmd, 4)
        contacts.append(v.state().in_collision)
    assert s >= 21.5, "the pilot did not get through"
    assert not any(contacts)


# --- yaw: ArduSub-style rate mode (default) and manual mode -----------------------------------

def _yaw_rate_ref(cfg: VehicleConfig, command: float) -> float:
    """The rate mode's specification: stick × full rate (ArduSub: stick × ACRO_YAW_P), rad/s."""
    return command * cfg.max_yaw_rate_deg_s * math.pi / 180.0


def _wrapped(angle: float) -> float:
    return (angle + math.pi) % (2 * math.pi) - math.pi


@pytest.mark.parametrize("scale", [1.0, 1.7])
@pytest.mark.parametrize(("surge", "yaw"), [(0.0, 0.2), (0.0, -0.45), (1.0, 0.2), (1.0, -0.35)])
def test_rate_mode_yaw_command_reaches_commanded_rate(scale, surge, yaw):
    cfg = VehicleConfig(thrust_scale=scale)
    assert cfg.yaw_mode == "rate" and cfg.stabilize
    v = Vehicle(None, cfg)
    _run(v, [surge, 0, 0, yaw], 6.0)
    rates = []
    for _ in range(90):
        v.step([surge, 0, 0, yaw], 4)
        rates.append(v.state().angular_velocity[2])
    assert np.mean(rates) == pytest.approx(_yaw_rate_ref(cfg, yaw), rel=0.02)
    assert np.ptp(rates) < 0.01 * abs(_yaw_rate_ref(cfg, yaw))  # steady, not oscillating
    if surge:
        assert v.state().linear_velocity[:2] @ v.state().linear_velocity[:2] > 0.3**2  # still under way


@pytest.mark.parametrize("command", [[1, -0.01, 0, 0], [1, 0.3, 0, 0], [0.5, -1, 0, 0]])
def test_rate_mode_holds_heading_against_sway_and_surge(command):
    # open loop these yaw off: the Munk moment (Y_v̇ ≠ X_u̇) and no linear yaw damping (N_r = 0)
    drifts = {}
    for mode in ("rate", "manual"):
        v = Vehicle(None, VehicleConfig(thrust_scale=1.7, yaw_mode=mode))
        v.reset([0, 0, 0], 0.7)
        _run(v, command, 10.0)
        drifts[mode] = abs(math.degrees(_wrapped(v.state().yaw - 0.7)))
    assert drifts["rate"] < 2.0
    assert drifts["manual"] > 20.0  # the disturbance is real


def test_heading_captured_when_stick_returns_to_centre():
    v = Vehicle(None, VehicleConfig(thrust_scale=1.7))
    _run(v, [1, 0, 0, 0.3], 2.0)  # turning at 0.8 rad/s at full surge
    released = v.state().yaw
    _run(v, [1, 0, 0, 0], 1.0)
    captured = v.state().yaw
    # ArduSub: 250 ms to slow down, then the heading of that moment is held; the rate loop's
    # time constant (I_z + N_ṙ)/kp = 0.05 s bounds the turn after release to ~0.8 × 0.3 rad
    assert 0.0 < _wrapped(captured - released) < 0.8 * 0.3
    _run(v, [1, 0, 0, 0], 10.0)
    assert abs(math.degrees(_wrapped(v.state().yaw - captured))) < 2.0


def test_rate_mode_saturates_at_the_thrusters_yaw_torque():
    # weak thrusters: full stick asks 2.65 rad/s, the thrusters sustain less
    cfg = VehicleConfig(thrust_scale=0.1)
    v = Vehicle(None, cfg)
    f_peak = 0.1 * float(_thrust_ref(np.linspace(0, 1, 20001)).max())
    arm = (0.156 + 0.111) / math.sqrt(2)  # yaw arm of a 45° horizontal thruster, m
    limit = math.sqrt(4 * f_peak * arm / CFG.quadratic_damping[5])  # N_r|r| r = N_max
    assert limit < _yaw_rate_ref(cfg, 1.0)
    _run(v, [0, 0, 0, 1.0], 8.0)
    assert v.state().angular_velocity[2] == pytest.approx(limit, rel=0.01)
    np.testing.assert_array_less(np.abs(v.thrust), f_peak + 1e-9)


def test_manual_yaw_is_a_torque_balanced_by_quadratic_damping():
    cfg = NEUTRAL.model_copy(update={"yaw_mode": "manual"})
    v = Vehicle(None, cfg)
    command = [0, 0, 0, 0.3]
    moment = float(allocation_matrix()[5] @ _thrust_ref(v.thruster_inputs(command)))
    _run(v, command, 10.0)
    expected = _steady(CFG.linear_damping[5], CFG.quadratic_damping[5], moment)
    assert v.state().angular_velocity[2] == pytest.approx(expected, rel=2e-3)
    # and stabilize=False is manual too
    v2 = Vehicle(None, NEUTRAL.model_copy(update={"stabilize": False}))
    np.testing.assert_allclose(v2.thruster_inputs(command), v.thruster_inputs(command))
