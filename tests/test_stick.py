"""Tests of sim.operator.stick: the operator's trained map of steady speed per stick command.

References: the yaw-rate mode's specification (stick × full rate, ArduSub's
``get_pilot_desired_yaw_rate``), the closed-form damping balance of manual
yaw (N_r|r| r = N, solved here with np.roots), and the simulated vehicle
itself holding each command (the map must predict what the operator gets).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from sim.operator import learn_stick_map
from sim.vehicle import Vehicle, VehicleConfig
from sim.vehicle.thrusters import allocation_matrix, thrust


def _simulated_yaw_rate(cfg: VehicleConfig, command: float, seconds: float = 6.0) -> float:
    v = Vehicle(None, cfg)
    for _ in range(int(seconds * 90)):
        v.step([0, 0, 0, command], cfg.physics_hz // 90)
    return float(v.state().angular_velocity[2])


def test_rate_mode_yaw_row_is_command_times_full_rate():
    cfg = VehicleConfig(thrust_scale=1.7)
    stick = learn_stick_map(Vehicle(None, cfg))
    full = math.radians(151.875)  # ACRO_YAW_P 3.375 × 4500 cdeg/s (ArduSub config.h)
    np.testing.assert_allclose(stick.speeds[3], stick.commands * full, rtol=1e-12, atol=1e-12)
    assert stick.command_for(np.array([0, 0, 0, 0.5]))[3] == pytest.approx(0.5 / full)
    assert stick.command_for(np.array([0, 0, 0, -0.2]))[3] == pytest.approx(-0.2 / full)
    for c in (0.1, 0.4):  # what the operator learnt is what the vehicle does
        assert _simulated_yaw_rate(cfg, c) == pytest.approx(np.interp(c, stick.commands, stick.speeds[3]),
                                                            rel=0.01)


def test_rate_mode_dead_band_and_saturation():
    cfg = VehicleConfig(thrust_scale=0.1, yaw_deadband=0.1)
    stick = learn_stick_map(Vehicle(None, cfg))
    assert 0.1 in stick.commands
    yaw = stick.speeds[3]
    assert np.all(yaw[stick.commands <= 0.1] == 0.0)
    full = math.radians(cfg.max_yaw_rate_deg_s)
    j = int(np.searchsorted(stick.commands, 0.2))
    assert yaw[j] == pytest.approx(full * (stick.commands[j] - 0.1) / 0.9)
    # the weak thrusters sustain less than the full rate: N_r|r| r = 4 f_peak · arm
    f_peak = float(thrust(np.linspace(0, 1, 20001), cfg.thrust_curve, 0.1).max())
    limit = math.sqrt(4 * f_peak * (0.156 + 0.111) / math.sqrt(2) / cfg.quadratic_damping[5])
    assert yaw[-1] == pytest.approx(limit, rel=1e-3)
    assert _simulated_yaw_rate(cfg, 1.0, seconds=8.0) == pytest.approx(limit, rel=0.01)
    # a wanted rate just above 0 needs a command just past the dead band
    assert 0.1 < stick.command_for(np.array([0, 0, 0, 0.01]))[3] < 0.11


@pytest.mark.parametrize("cfg", [VehicleConfig(yaw_mode="manual"), VehicleConfig(stabilize=False)])
def test_manual_yaw_row_is_the_damping_balance(cfg):
    v = Vehicle(None, cfg)
    stick = learn_stick_map(v)
    c9, c7, c5, c3, c1 = cfg.thrust_curve
    for j in (10, 25, 40):
        inputs = v.thruster_inputs([0, 0, 0, stick.commands[j]])
        moment = allocation_matrix()[5] @ np.polyval([c9, 0, c7, 0, c5, 0, c3, 0, c1, 0], inputs)
        roots = np.roots([cfg.quadratic_damping[5], cfg.linear_damping[5], -moment])
        assert stick.speeds[3, j] == pytest.approx(float(roots[roots.real > 0].real[0]), rel=1e-9)
    assert stick.speeds[3, -1] > 3.0  # torque mode: ~3.9 rad/s at full stick


def test_surge_row_unchanged_by_the_yaw_mode():
    rate = learn_stick_map(Vehicle(None, VehicleConfig()))
    manual = learn_stick_map(Vehicle(None, VehicleConfig(yaw_mode="manual")))
    np.testing.assert_array_equal(rate.speeds[:3], manual.speeds[:3])
