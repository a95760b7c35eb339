"""What the operator learnt in training about the stick: steady speed per command, per axis.

Participants trained for 5 min on the vehicle before the trials (paper IV-B).
The synthetic operator's version of that training is a table of the steady
speed each normalised command gives on each axis, computed from the
vehicle's own thruster mixing, T200 thrust curve and damping
(:mod:`sim.vehicle`): at steady state the thrust on an axis balances
d_lin·u + d_quad·u|u|. The operator inverts the table to choose a command
for the speed it wants.

Yaw depends on the vehicle's mode. In the stabilised yaw-rate mode
(``VehicleConfig.yaw_mode = "rate"``, ArduSub STABILIZE / DEPTH HOLD) the
stick commands a yaw rate, and the table holds the controller's steady
state (:func:`sim.vehicle.yaw_control.steady_yaw_rate`: command × the full
rate, outside the dead band, up to the rate the thrusters can sustain). In
manual yaw (``yaw_mode = "manual"`` or ``stabilize = False``) the stick is
a yaw torque and the table is the damping balance, as for the other axes.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["StickMap", "learn_stick_map"]

_WRENCH_AXES = (0, 1, 2, 5)  # surge, sway, heave, yaw in (X, Y, Z, K, M, N)


@dataclass(frozen=True)
class StickMap:
    """Steady speed against normalised command, per axis.

    Attributes
    ----------
    commands : ndarray of shape (m,)
        Command magnitudes, increasing from 0 to 1.
    speeds : ndarray of shape (4, m)
        Steady speed for each (surge, sway, heave: m/s; yaw: rad/s), increasing.
    """

    commands: np.ndarray
    speeds: np.ndarray

    def command_for(self, desired: np.ndarray) -> np.ndarray:
        """Commands (4,) that give the desired speeds (4,) (saturating at ±1)."""
        d = np.asarray(desired, float)
        out = np.empty(4)
        for a in range(4):
            out[a] = np.sign(d[a]) * np.interp(abs(d[a]), self.speeds[a], self.commands)
        return out

    @property
    def full(self) -> np.ndarray:
        """Steady speed at full command, per axis, shape (4,)."""
        return self.speeds[:, -1]


def learn_stick_map(vehicle, *, n: int = 41) -> StickMap:
    """Build the :class:`StickMap` of a :class:`sim.vehicle.Vehicle`.

    Each axis is commanded alone; the thruster inputs come from the vehicle's
    own mixing (``Vehicle.thruster_inputs``), thrust from its T200 curve, and
    the steady speed solves the axis' damping balance
    (``Hydrodynamics.steady_speed``). In yaw-rate mode the yaw row is the
    rate controller's steady state instead
    (:func:`sim.vehicle.yaw_control.steady_yaw_rate`), and the grid gains the
    dead band's edge (``yaw_deadband``), where the commanded rate starts.

    Parameters
    ----------
    vehicle : sim.vehicle.Vehicle
    n : int, default=41
        Number of evenly spaced command magnitudes in [0, 1].
    """
    from ..vehicle import Hydrodynamics
    from ..vehicle.thrusters import allocation_matrix, thrust
    from ..vehicle.yaw_control import steady_yaw_rate, uses_rate_mode

    cfg = vehicle.config
    hydro = Hydrodynamics.from_config(cfg)
    alloc = allocation_matrix()
    rate_mode = uses_rate_mode(cfg)
    commands = np.linspace(0.0, 1.0, n)
    if rate_mode and 0.0 < cfg.yaw_deadband:
        commands = np.unique(np.append(commands, cfg.yaw_deadband))
    speeds = np.zeros((4, len(commands)))
    for a, w_axis in enumerate(_WRENCH_AXES):
        for j, c in enumerate(commands[1:], start=1):
            if rate_mode and w_axis == 5:
                speeds[a, j] = steady_yaw_rate(float(c), cfg)
                continue
            cmd = np.zeros(4)
            cmd[a] = c
            force = alloc @ thrust(vehicle.thruster_inputs(cmd), cfg.thrust_curve, cfg.thrust_scale)
            speeds[a, j] = hydro.steady_speed(w_axis, float(force[w_axis]))
    speeds = np.maximum.accumulate(speeds, axis=1)  # guard np.interp against flat spots
    return StickMap(commands=commands, speeds=speeds)
