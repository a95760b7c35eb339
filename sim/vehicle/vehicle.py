"""The simulated BlueROV2 Heavy: one MuJoCo model with the facility, stepped with Fossen forces."""

from __future__ import annotations

import math
from dataclasses import dataclass

import mujoco
import numpy as np

from ..world import Facility
from .config import VehicleConfig
from .hydrodynamics import Hydrodynamics
from .thrusters import (
    DIRECTIONS,
    POSITIONS,
    allocation_matrix,
    inputs_for_thrust,
    inverse_thrust_table,
    max_thrust,
    mixing_matrix,
    thrust,
)
from .yaw_control import HOLD_CAPTURE_S, commanded_yaw_rate, uses_rate_mode


@dataclass(frozen=True)
class VehicleState:
    """The vehicle at one instant.

    Attributes
    ----------
    time : float
        Simulation time since :meth:`Vehicle.reset`, s.
    position : ndarray of shape (3,)
        Body origin (= CG), world frame, m.
    orientation : ndarray of shape (4,)
        Body-to-world rotation as a unit quaternion (x, y, z, w).
    linear_velocity : ndarray of shape (3,)
        World frame, m/s.
    angular_velocity : ndarray of shape (3,)
        World frame, rad/s (its z is the yaw rate).
    body_velocity : ndarray of shape (6,)
        Fossen's ν = (u, v, w, p, q, r), body frame FLU, m/s and rad/s.
    in_collision : bool
        Whether the hull touches or penetrates the facility (a MuJoCo contact
        between the hull geom and a facility geom).
    """

    time: float
    position: np.ndarray
    orientation: np.ndarray
    linear_velocity: np.ndarray
    angular_velocity: np.ndarray
    body_velocity: np.ndarray
    in_collision: bool

    def rotation(self) -> np.ndarray:
        """Body-to-world rotation matrix, shape (3, 3)."""
        x, y, z, w = self.orientation
        return np.array([
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ])

    @property
    def yaw(self) -> float:
        """Heading, rad (z-y-x Euler angle)."""
        x, y, z, w = self.orientation
        return math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))


def model_xml(facility: Facility | None, cfg: VehicleConfig) -> str:
    """MJCF of the vehicle (a free body with a box hull) inside the facility's static geoms."""
    hx, hy, hz = (s / 2 for s in cfg.hull_size)
    sites = "\n".join(
        f'<site name="thruster_{i}" pos="{p[0]:g} {p[1]:g} {p[2]:g}" size="0.02"/>'
        for i, p in enumerate(POSITIONS))
    geoms = facility.mjcf_geoms() if facility is not None else ""
    assets = facility.mjcf_assets() if facility is not None else ""
    ix, iy, iz = cfg.inertia
    # The forward camera (sim.camera.RovCamera): at the front face of the hull on its axis,
    # looking along body +x; MuJoCo cameras look along their −z with +y up, so its x axis is
    # body −y and its y axis body +z. fovy 64.4° = an 80° horizontal FOV at 4:3.
    return f"""<mujoco model="bluerov2_heavy">
<option timestep="{1.0 / cfg.physics_hz:.12g}" gravity="0 0 0" density="0" viscosity="0"/>
<visual>
<headlight ambient="0.35 0.35 0.35" diffuse="0.65 0.65 0.65" specular="0 0 0"/>
<map znear="0.001"/>
</visual>
<asset>
{assets}
</asset>
<worldbody>
{geoms}
<body name="rov" pos="0 0 0">
<freejoint name="rov"/>
<inertial pos="0 0 0" mass="{cfg.mass:g}" diaginertia="{ix:g} {iy:g} {iz:g}"/>
<geom name="hull" type="box" size="{hx:g} {hy:g} {hz:g}" contype="1" conaffinity="2"
      friction="{cfg.friction:g} 0.005 0.0001" rgba="0.1 0.3 0.8 1"/>
{sites}
<camera name="rov_camera" pos="{hx:g} 0 0" xyaxes="0 -1 0 0 0 1" fovy="64.4"/>
</body>
</worldbody>
</mujoco>
"""


class Vehicle:
    """A BlueROV2 Heavy in a facility (or in open water when ``facility`` is None).

    Parameters
    ----------
    facility : Facility or None
        Its primitive geoms become static collision geoms of the model.
    config : VehicleConfig, optional
    physics_hz : int, optional
        Overrides ``config.physics_hz`` (the trial loop passes its own rate).

    Notes
    -----
    Each physics step applies, through ``xfrc_applied``, the wrench of
    :class:`~sim.vehicle.hydrodynamics.Hydrodynamics` (thrusters, buoyancy and
    restoring moments, added mass, linear and quadratic damping).

    With ``config.stabilize`` the thrusters also hold roll and pitch level,
    and with ``config.yaw_mode == "rate"`` the yaw stick commands a yaw rate
    with heading hold (:mod:`sim.vehicle.yaw_control`); those torques go
    through the same allocation as the pilot's thrust and saturate with it.
    """

    def __init__(self, facility: Facility | None, config: VehicleConfig | None = None, *,
                 physics_hz: int | None = None) -> None:
        cfg = VehicleConfig() if config is None else config
        if physics_hz is not None:
            cfg = cfg.model_copy(update={"physics_hz": int(physics_hz)})
            VehicleConfig.model_validate(cfg.model_dump())
        self.config = cfg
        self.model = mujoco.MjModel.from_xml_string(model_xml(facility, cfg))
        self.data = mujoco.MjData(self.model)
        self._body = self.model.body("rov").id
        self._hull = self.model.geom("hull").id
        self._hydro = Hydrodynamics.from_config(cfg)
        self._alloc = allocation_matrix()
        self._f_max = max_thrust(cfg.thrust_curve, cfg.thrust_scale)
        self._mix = mixing_matrix(self._alloc, self._f_max)
        self._inverse = inverse_thrust_table(cfg.thrust_curve, cfg.thrust_scale)
        self._rate_mode = uses_rate_mode(cfg)
        self._stab3 = np.linalg.pinv(self._alloc)[:, 3:6]  # thrust (N) per N·m of roll, pitch, yaw
        self._stab = self._stab3[:, :2]
        self._stab_peak = tuple(float(x) for x in np.abs(self._stab3).max(axis=0))
        self._pilot, self._torque = np.zeros(len(POSITIONS)), (0.0, 0.0, 0.0)
        # yaw hold: heading to hold (rad), time of the last off-centre yaw stick (s)
        self._yaw_target, self._yaw_input_t = 0.0, -math.inf
        self._last_key: tuple | None = None  # the last command step() was given, and its
        self._last: tuple = ()  # pilot thrusts, wrench and peak
        self.reset(np.zeros(3), 0.0)

    @property
    def time(self) -> float:
        """Simulation time since the last reset, s."""
        return float(self.data.time)

    @property
    def dt(self) -> float:
        """Physics time step, s."""
        return float(self.model.opt.timestep)

    def reset(self, position, yaw: float) -> None:
        """Put the vehicle at rest at ``position`` (m) with heading ``yaw`` (rad), level; time 0."""
        mujoco.mj_resetData(self.model, self.data)
        self.data.qpos[:3] = np.asarray(position, float)
        self.data.qpos[3:7] = [math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2)]
        mujoco.mj_forward(self.model, self.data)
        self._yaw_target, self._yaw_input_t = float(yaw), -math.inf
        self._torque = (0.0, 0.0, 0.0)

    def thruster_inputs(self, command) -> np.ndarray:
        """Normalised thruster inputs V (8,) for a pilot command (surge, sway, heave, yaw) ∈ [−1, 1].

        The pilot's part only: in yaw-rate mode the yaw stick is a rate
        command to the controller, not a torque, so it does not enter here.
        """
        return inputs_for_thrust(self._pilot_thrust(command), self._inverse)

    def _pilot_thrust(self, command) -> np.ndarray:
        cmd = np.minimum(np.maximum(np.asarray(command, float), -1.0), 1.0)  # = np.clip, faster
        if self._rate_mode:
            cmd = cmd * np.array([1.0, 1.0, 1.0, 0.0])
        f = self._mix @ cmd
        peak = np.abs(f).max()
        return f * (self._f_max / peak) if peak > self._f_max else f

    def step(self, command, n_substeps: int = 1) -> None:
        """Advance ``n_substeps`` physics steps holding a pilot command.

        Parameters
        ----------
        command : array-like of shape (4,)
            Surge, sway, heave, yaw, each normalised to [−1, 1] (clipped).
        n_substeps : int, default=1
            Number of physics steps of ``1/physics_hz`` s.
        """
        cfg, wrench = self.config, self._hydro.wrench
        key = tuple(np.asarray(command, float).reshape(-1).tolist())
        if key != self._last_key:  # the trial holds a command over several calls
            pilot = thrust(self.thruster_inputs(command), cfg.thrust_curve, cfg.thrust_scale)  # = demand
            rate_cmd = commanded_yaw_rate(key[3], cfg) if self._rate_mode else 0.0
            self._last_key = key
            self._last = (pilot, (self._alloc @ pilot).tolist(), float(np.abs(pilot).max()), rate_cmd)
        pilot, pilot_wrench, pilot_peak, rate_cmd = self._last
        d, body, model = self.data, self._body, self.model
        xmat, qvel, xfrc = d.xmat[body], d.qvel, d.xfrc_applied[body]  # views
        kp, kd, f_max = cfg.stabilize_kp, cfg.stabilize_kd, self._f_max
        stabilize, rate_mode = cfg.stabilize, self._rate_mode
        s_roll, s_pitch, s_yaw = self._stab_peak
        # yaw hold (sim.vehicle.yaw_control): heading target, gains, limits
        psi_t, input_t = self._yaw_target, self._yaw_input_t
        k_ang, k_rate = cfg.yaw_angle_p, cfg.yaw_rate_kp
        e_max, dt = math.radians(cfg.yaw_error_max_deg), self.dt
        stab = self._stab3 if rate_mode else self._stab
        two_pi, pi = 2.0 * math.pi, math.pi
        t = float(d.time)
        atan2, asin = math.atan2, math.asin
        mj_step, matmul = mujoco.mj_step, np.matmul
        force, moment = xfrc[:3], xfrc[3:]
        # views of MuJoCo's buffers, made once: they follow every mj_step
        rot = xmat.reshape(3, 3)
        rot_t, lin_v, ang_v = rot.T, qvel[:3], qvel[3:6]
        torque = (0.0, 0.0, 0.0)
        for _ in range(int(n_substeps)):
            nu = (rot_t @ lin_v).tolist() + ang_v.tolist()
            r_mat = xmat.tolist()
            up = r_mat[6:9]  # third row of R: world up in body coordinates
            tau = pilot_wrench
            if stabilize:
                roll = atan2(up[1], up[2])
                pitch = -asin(max(-1.0, min(1.0, up[0])))
                yaw_torque = 0.0
                if rate_mode:
                    psi = atan2(r_mat[3], r_mat[0])
                    if rate_cmd != 0.0:  # stick off centre: the target follows the rate
                        psi_t += rate_cmd * dt
                        input_t = t
                    elif t < input_t + HOLD_CAPTURE_S:  # centred: slow down, re-capture the heading
                        psi_t = psi
                    err = (psi_t - psi + pi) % two_pi - pi
                    err = e_max if err > e_max else (-e_max if err < -e_max else err)
                    psi_t = psi + err  # a target past the error limit is dragged along
                    yaw_torque = k_rate * (rate_cmd + k_ang * err - nu[5])
                torque = (-kp * roll - kd * nu[3], -kp * pitch - kd * nu[4], yaw_torque)
                if pilot_peak + s_roll * abs(torque[0]) + s_pitch * abs(torque[1]) \
                        + s_yaw * abs(yaw_torque) <= f_max:
                    # B·pinv(B) = I: the holds add exactly their roll, pitch and yaw torque
                    tau = pilot_wrench[:3] + [pilot_wrench[3] + torque[0],
                                              pilot_wrench[4] + torque[1], pilot_wrench[5] + yaw_torque]
                else:  # saturated: clip each thruster, as the hardware would
                    f = np.clip(pilot + stab @ np.array(torque if rate_mode else torque[:2]),
                                -f_max, f_max)
                    tau = (self._alloc @ f).tolist()
            w = np.array(wrench(nu, up, tau))
            matmul(rot, w[:3], out=force)  # body → world, straight into xfrc_applied
            matmul(rot, w[3:], out=moment)
            mj_step(model, d)
            t += dt
        self._pilot, self._torque = pilot, torque
        self._yaw_target, self._yaw_input_t = psi_t, input_t

    @property
    def thrust(self) -> np.ndarray:
        """Thrust of each thruster during the last physics step, N, shape (8,)."""
        return np.clip(self._pilot + self._stab3 @ np.array(self._torque), -self._f_max, self._f_max)

    def in_collision(self) -> bool:
        """Whether the hull is in contact with the facility now."""
        d = self.data
        n = d.ncon
        if n == 0:
            return False
        con, hull = d.contact, self._hull
        return any((g1 == hull or g2 == hull) and dist <= 0.0
                   for (g1, g2), dist in zip(con.geom[:n].tolist(), con.dist[:n].tolist(), strict=True))

    def state(self) -> VehicleState:
        """The current :class:`VehicleState`."""
        d = self.data
        rot = d.xmat[self._body].reshape(3, 3)
        w, x, y, z = d.qpos[3:7].tolist()
        omega_b = d.qvel[3:6].copy()
        v_w = d.qvel[:3].copy()
        return VehicleState(
            time=float(d.time),
            position=d.qpos[:3].copy(),
            orientation=np.array([x, y, z, w]) / math.sqrt(w * w + x * x + y * y + z * z),
            linear_velocity=v_w,
            angular_velocity=rot @ omega_b,
            body_velocity=np.concatenate([rot.T @ v_w, omega_b]),
            in_collision=self.in_collision(),
        )


__all__ = ["DIRECTIONS", "POSITIONS", "Vehicle", "VehicleState", "model_xml"]
