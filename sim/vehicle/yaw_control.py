"""ArduSub-style yaw-rate stabilisation: the yaw stick commands a yaw rate, heading held when centred.

ArduSub's STABILIZE and DEPTH HOLD modes (``ArduSub/mode_stabilize.cpp``,
``mode_althold.cpp``) turn the pilot's yaw stick into a yaw-rate target,
``get_pilot_desired_yaw_rate`` = stick × ``ACRO_YAW_P``; while the stick is
off centre the attitude controller follows that rate, and when it returns
to centre the vehicle is given 250 ms to slow down (target rate 0, the
heading to hold re-captured each cycle) and then holds the heading
captured at that moment. ArduPilot's attitude controller
(``AC_AttitudeControl``) is a cascade: the heading target integrates the
commanded rate, rate target = commanded rate + angle P × heading error,
and the rate loop turns the rate error into a yaw torque.

Here the same structure, with the rate loop a proportional gain in
physical units (N·m·s/rad), run in :meth:`sim.vehicle.Vehicle.step` at the
physics rate on plain floats (the per-step arithmetic is written out
there). This module holds the parts computed once per command and the
controller's steady state, which the operator's stick map
(:func:`sim.operator.stick.learn_stick_map`) is built from:

* the heading target integrates the commanded rate, so at steady state the
  heading error is constant and the rate error zero: a held command gives
  exactly its commanded rate whenever the thrusters can supply the torque
  that balances the yaw damping at that rate;
* otherwise the rate is the one the saturated yaw torque sustains,
  d_lin·r + d_quad·r|r| = N_max (at rest, every horizontal thruster at its
  peak thrust).
"""

from __future__ import annotations

import math

import numpy as np

from .config import VehicleConfig

__all__ = ["HOLD_CAPTURE_S", "commanded_yaw_rate", "max_yaw_torque", "steady_yaw_rate", "uses_rate_mode"]

#: Time the vehicle is given to slow down after the stick returns to centre before
#: the heading to hold is captured, s (ArduSub ``mode_stabilize.cpp``: 250 ms).
HOLD_CAPTURE_S = 0.25


def uses_rate_mode(cfg: VehicleConfig) -> bool:
    """Whether the yaw stick commands a yaw rate (stabilised mode with ``yaw_mode="rate"``)."""
    return bool(cfg.stabilize) and cfg.yaw_mode == "rate"


def commanded_yaw_rate(command: float, cfg: VehicleConfig) -> float:
    """Yaw-rate target of a normalised yaw stick command, rad/s (counter-clockwise positive).

    The command is clipped to [−1, 1]; within ``yaw_deadband`` it is 0, and
    the rest of the range is rescaled linearly to the full rate
    ``max_yaw_rate_deg_s``.
    """
    c = min(1.0, max(-1.0, float(command)))
    db = float(cfg.yaw_deadband)
    mag = abs(c)
    if mag <= db:
        return 0.0
    return math.copysign(math.radians(cfg.max_yaw_rate_deg_s) * (mag - db) / (1.0 - db), c)


def max_yaw_torque(alloc: np.ndarray, f_max: float) -> float:
    """Largest yaw moment the thrusters can give, N·m: each at ±``f_max`` with the sign of its yaw arm.

    Parameters
    ----------
    alloc : ndarray of shape (6, n)
        Allocation matrix B (:func:`sim.vehicle.thrusters.allocation_matrix`).
    f_max : float
        Peak thrust of one thruster, N.
    """
    return float(f_max * np.abs(alloc[5]).sum())


def steady_yaw_rate(command: float, cfg: VehicleConfig) -> float:
    """Steady yaw rate at rest of a held yaw command in rate mode, rad/s.

    The commanded rate (:func:`commanded_yaw_rate`) when the thrusters can
    balance the yaw damping there, else the rate the largest yaw torque
    sustains (:meth:`Hydrodynamics.steady_speed` on the yaw axis).
    """
    from .hydrodynamics import Hydrodynamics
    from .thrusters import allocation_matrix, max_thrust

    target = commanded_yaw_rate(command, cfg)
    torque = max_yaw_torque(allocation_matrix(), max_thrust(cfg.thrust_curve, cfg.thrust_scale))
    limit = Hydrodynamics.from_config(cfg).steady_speed(5, torque)
    return math.copysign(min(abs(target), limit), target)
