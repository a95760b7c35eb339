"""Fossen's 6-DOF model of the vehicle, and how it is fed to MuJoCo.

The model (Fossen 2021, *Handbook of Marine Craft Hydrodynamics and Motion
Control*, 2nd ed., eq. 7.190, CG at the body origin, no current):

    (M_RB + M_A) ν̇ + C_RB(ν) ν + C_A(ν) ν + D(ν) ν + g(η) = τ_thr

with ν = (u, v, w, p, q, r) in the body frame, diagonal M_A = diag(a),
D(ν) = diag(d_lin + d_quad·|ν|), and for diagonal M_A

    C_RB(ν) ν = (m ω × v,  ω × I ω)
    C_A(ν) ν  = (ω × (A_v v),  v × (A_v v) + ω × (A_ω ω)).

MuJoCo integrates only the rigid body, M_RB ν̇ + C_RB ν = τ_applied. Its
fluid model has no buoyancy and drops the ν̇ term of added mass, and applying
``−M_A ν̇`` with the previous step's acceleration is unstable when M_A is as
large as M_RB (here Z_ẇ = 18.7 kg > m = 13.5 kg). Instead we solve Fossen's
equation for ν̇ and apply the wrench that makes MuJoCo's rigid body reach it:

    τ_applied = M_RB ν̇* + C_RB ν,  ν̇* = (M_RB + M_A)⁻¹ (τ − C_RB ν),

i.e. ``τ_applied = K τ + (1 − K) C_RB ν`` with K = M_RB (M_RB + M_A)⁻¹
(diagonal). No acceleration from a previous step enters, so the scheme is
as stable as MuJoCo's integrator on the hydrodynamic forces themselves.
Contacts act on M_RB alone (MuJoCo's contact solver does not see M_A): a
limitation for collision response only, not for free motion. MuJoCo's own
gravity is switched off; weight and buoyancy are part of g(η).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .config import VehicleConfig


@dataclass(frozen=True)
class Hydrodynamics:
    """Constant matrices of the model, precomputed from a :class:`VehicleConfig`."""

    mass: float
    inertia: np.ndarray  # [3] kg m²
    added: np.ndarray  # [6] magnitudes of the M_A diagonal
    d_lin: np.ndarray  # [6]
    d_quad: np.ndarray  # [6]
    gain: np.ndarray  # [6] K = M_RB / (M_RB + M_A)
    weight: float  # N
    buoyancy: float  # N
    r_b: np.ndarray  # [3] CB relative to CG, body, m

    @classmethod
    def from_config(cls, cfg: VehicleConfig) -> Hydrodynamics:
        inertia = np.asarray(cfg.inertia, float)
        m_rb = np.concatenate([[cfg.mass] * 3, inertia])
        added = np.asarray(cfg.added_mass, float)
        return cls(cfg.mass, inertia, added, np.asarray(cfg.linear_damping, float),
                   np.asarray(cfg.quadratic_damping, float), m_rb / (m_rb + added),
                   cfg.mass * cfg.gravity,
                   cfg.water_density * cfg.gravity * cfg.displaced_volume,
                   np.asarray(cfg.center_of_buoyancy, float))

    def wrench(self, nu, up, tau_thr) -> list[float]:
        """The body-frame wrench to apply to MuJoCo's rigid body.

        Written out in scalars: on 6-vectors this is ~20× faster than NumPy's
        small-array calls, and it runs at every physics step.

        Parameters
        ----------
        nu : sequence of 6 float
            Body velocity (u, v, w, p, q, r), m/s and rad/s.
        up : sequence of 3 float
            World up (+z) in body coordinates: the third row of the
            body-to-world rotation R.
        tau_thr : sequence of 6 float
            Thruster wrench, body frame, N and N·m.

        Returns
        -------
        list of 6 float
            Force (N) and moment (N·m), body frame.
        """
        u, v, w, p, q, r = nu
        m = self.mass
        ix, iy, iz = self._inertia
        ax, ay, az, ak, am, an = self._added
        # g(η): world up in body coordinates
        ux, uy, uz = up
        bx, by, bz = self.buoyancy * ux, self.buoyancy * uy, self.buoyancy * uz
        xb, yb, zb = self._r_b
        net = self._net
        # per axis: K (τ + g − D(ν)ν − C_A ν) + (1 − K) C_RB ν, with
        # C_RB ν = (m ω×v, ω×Iω) and C_A ν = (ω×(A_v v), v×(A_v v) + ω×(A_ω ω))
        au, av, aw = ax * u, ay * v, az * w
        ap, aq, ar = ak * p, am * q, an * r
        (l0, l1, l2, l3, l4, l5), (q0, q1, q2, q3, q4, q5) = self._d_lin, self._d_quad
        (k0, k1, k2, k3, k4, k5), (c0, c1, c2, c3, c4, c5) = self._gain, self._one_minus_gain
        t0, t1, t2, t3, t4, t5 = tau_thr
        return [
            k0 * (t0 + net * ux - (l0 + q0 * abs(u)) * u - (q * aw - r * av)) + c0 * (m * (q * w - r * v)),
            k1 * (t1 + net * uy - (l1 + q1 * abs(v)) * v - (r * au - p * aw)) + c1 * (m * (r * u - p * w)),
            k2 * (t2 + net * uz - (l2 + q2 * abs(w)) * w - (p * av - q * au)) + c2 * (m * (p * v - q * u)),
            k3 * (t3 + (yb * bz - zb * by) - (l3 + q3 * abs(p)) * p
                  - (v * aw - w * av + q * ar - r * aq)) + c3 * (q * iz * r - r * iy * q),
            k4 * (t4 + (zb * bx - xb * bz) - (l4 + q4 * abs(q)) * q
                  - (w * au - u * aw + r * ap - p * ar)) + c4 * (r * ix * p - p * iz * r),
            k5 * (t5 + (xb * by - yb * bx) - (l5 + q5 * abs(r)) * r
                  - (u * av - v * au + p * aq - q * ap)) + c5 * (p * iy * q - q * ix * p),
        ]

    def __post_init__(self) -> None:
        # plain-float copies for the scalar kernel
        object.__setattr__(self, "_inertia", tuple(float(x) for x in self.inertia))
        object.__setattr__(self, "_added", tuple(float(x) for x in self.added))
        object.__setattr__(self, "_d_lin", tuple(float(x) for x in self.d_lin))
        object.__setattr__(self, "_d_quad", tuple(float(x) for x in self.d_quad))
        object.__setattr__(self, "_gain", tuple(float(x) for x in self.gain))
        object.__setattr__(self, "_r_b", tuple(float(x) for x in self.r_b))
        object.__setattr__(self, "_one_minus_gain", tuple(1.0 - k for k in self._gain))
        object.__setattr__(self, "_net", float(self.buoyancy - self.weight))

    def steady_speed(self, axis: int, force: float) -> float:
        """Speed at which damping balances a constant force on one axis: d_lin·u + d_quad·u|u| = F."""
        a, b = self.d_quad[axis], self.d_lin[axis]
        s = np.sign(force)
        if a == 0:
            return force / b
        return float(s * (-b + np.sqrt(b * b + 4 * a * abs(force))) / (2 * a))
