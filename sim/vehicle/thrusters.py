"""BlueROV2 Heavy thrusters: geometry, allocation matrix, mixing, T200 thrust curve.

Geometry: von Benzon et al. (2022), J. Mar. Sci. Eng. 10, 1898, section 2
(thruster placement; with the corrected angle of thruster 3 noted in
github.com/ViktorNfa/bluerov2_dynamics), converted from FRD to FLU (y and z
mirrored). Four horizontal thrusters sit at the corners, (±0.156, ±0.111,
−0.085) m, their axes at 45° (the "vectored" frame); four vertical ones at
(±0.12, ±0.218, 0) m push along +z for a positive input.

Allocation: τ = B·f with B (6 × 8) = [eᵢ; rᵢ × eᵢ] (Fossen 2021, §11.2).
Mixing, in the spirit of ArduSub's ``AP_Motors6DOF`` factor tables: a pilot
command on an axis maps to per-thruster *thrust* by the pseudo-inverse of B,
scaled so a full command on one axis drives the busiest thruster to the
curve's peak thrust; a combination that exceeds it is scaled down as a
whole; each thrust is then turned into the normalised input V that gives it
on the T200 curve. Because the pseudo-inverse solves for the whole wrench, a
surge command produces no pitch moment although the horizontal thrusters sit
below the CG.
"""

from __future__ import annotations

import numpy as np

_S = 1.0 / np.sqrt(2.0)

#: Thruster positions, body FLU, m: 4 horizontal (FR, FL, RR, RL), 4 vertical (FR, FL, RR, RL).
POSITIONS = np.array([
    [0.156, -0.111, -0.085], [0.156, 0.111, -0.085], [-0.156, -0.111, -0.085], [-0.156, 0.111, -0.085],
    [0.120, -0.218, 0.0], [0.120, 0.218, 0.0], [-0.120, -0.218, 0.0], [-0.120, 0.218, 0.0],
])
#: Thrust directions for a positive input, body FLU (unit vectors).
DIRECTIONS = np.array([
    [_S, _S, 0.0], [_S, -_S, 0.0], [-_S, _S, 0.0], [-_S, -_S, 0.0],
    [0.0, 0.0, 1.0], [0.0, 0.0, 1.0], [0.0, 0.0, 1.0], [0.0, 0.0, 1.0],
])

COMMAND_AXES = (0, 1, 2, 5)  # surge, sway, heave, yaw in the wrench (X, Y, Z, K, M, N)


def allocation_matrix(positions: np.ndarray = POSITIONS, directions: np.ndarray = DIRECTIONS) -> np.ndarray:
    """B of shape (6, n): body wrench (N, N·m) per newton of each thruster."""
    return np.vstack([directions.T, np.cross(positions, directions).T])


def mixing_matrix(alloc: np.ndarray, f_max: float) -> np.ndarray:
    """Thrust per thruster (N) per unit command, shape (n, 4) (surge, sway, heave, yaw).

    Column a is ``pinv(B)[:, a]`` scaled so that its busiest thruster gives ``f_max``.
    """
    mix = np.linalg.pinv(alloc)[:, COMMAND_AXES]
    return f_max * mix / np.abs(mix).max(axis=0, keepdims=True)


def thrust(inputs: np.ndarray, coeffs, scale: float = 1.0) -> np.ndarray:
    """T200 thrust (N) for normalised inputs V ∈ [−1, 1] (von Benzon eq. 18), any shape."""
    v = np.minimum(np.maximum(inputs, -1.0), 1.0)  # = np.clip, without its wrappers
    v2 = v * v
    c9, c7, c5, c3, c1 = coeffs
    return scale * v * (c1 + v2 * (c3 + v2 * (c5 + v2 * (c7 + v2 * c9))))


def max_thrust(coeffs, scale: float = 1.0) -> float:
    """Largest thrust of the curve over V ∈ [0, 1], N."""
    return float(thrust(np.linspace(0.0, 1.0, 2001), coeffs, scale).max())


def inverse_thrust_table(coeffs, scale: float = 1.0, n: int = 4001) -> tuple[np.ndarray, np.ndarray]:
    """(thrust, input) samples of the curve's rising branch, for ``np.interp`` inversion."""
    v = np.linspace(0.0, 1.0, n)
    f = thrust(v, coeffs, scale)
    peak = int(np.argmax(f))
    f, v = f[: peak + 1], v[: peak + 1]
    if np.any(np.diff(f) <= 0):
        raise ValueError("the thrust curve must rise from 0 to its peak")
    return f, v


def inputs_for_thrust(force: np.ndarray, table: tuple[np.ndarray, np.ndarray]) -> np.ndarray:
    """Normalised inputs V that give ``force`` (N) on the curve's rising branch (odd curve)."""
    f, v = table
    return np.sign(force) * np.interp(np.abs(force), f, v)
