"""What the operator learnt in training about the stick: steady speed per command, per axis.

Participants trained for 5 min on the vehicle before the trials (paper IV-B).
The synthetic operator's version of that training is a table of the steady
speed each normalised command gives on each axis, computed from the
vehicle's own thruster mixing, T200 thrust curve and damping
(:mod:`sim.vehicle`): at steady state the thrust on an axis balances
d_lin·u + d_quad·u|u|. The operator inverts the table to choose a command
for the speed it wants.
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
    (``Hydrodynamics.steady_speed``).
    """
    from ..vehicle import Hydrodynamics
    from ..vehicle.thrusters import allocation_matrix, thrust

    cfg = vehicle.config
    hydro = Hydrodynamics.from_config(cfg)
    alloc = allocation_matrix()
    commands = np.linspace(0.0, 1.0, n)
    speeds = np.zeros((4, n))
    for a, w_axis in enumerate(_WRENCH_AXES):
        for j, c in enumerate(commands[1:], start=1):
            cmd = np.zeros(4)
            cmd[a] = c
            force = alloc @ thrust(vehicle.thruster_inputs(cmd), cfg.thrust_curve, cfg.thrust_scale)
            speeds[a, j] = hydro.steady_speed(w_axis, float(force[w_axis]))
    speeds = np.maximum.accumulate(speeds, axis=1)  # guard np.interp against flat spots
    return StickMap(commands=commands, speeds=speeds)
