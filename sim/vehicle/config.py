"""BlueROV2 Heavy parameters: every default in one place.

Identification of von Benzon et al. (2022), "An Open-Source Benchmark
Simulator: Control of a BlueROV2 Underwater Robot", J. Mar. Sci. Eng. 10,
1898, doi:10.3390/jmse10121898, Table A1, with the sign fixes noted in
github.com/ViktorNfa/bluerov2_dynamics (the table prints added-mass and
damping derivatives as positive numbers; as hydrodynamic derivatives they
are negative). Here every coefficient is stored as a positive magnitude:
``added_mass = (−X_u̇, −Y_v̇, −Z_ẇ, −K_ṗ, −M_q̇, −N_ṙ)``, ``linear_damping =
(−X_u, …)``, ``quadratic_damping = (−X_u|u|, …)``.

Frames: world z up (MuJoCo); body frame FLU (x forward, y left, z up, the
ROS convention). The paper works in NED / FRD; diagonal matrices are the
same in both, the buoyancy offset flips sign (CB 1 cm *above* the CG:
z_b = −0.01 m in FRD is +0.01 m here), and the thruster geometry is
mirrored in y and z.
"""

from __future__ import annotations

from typing import Literal

from pydantic import Field

from nirsflow.config import StrictModel

Vec3 = tuple[float, float, float]
Vec6 = tuple[float, float, float, float, float, float]


class VehicleConfig(StrictModel):
    """Rigid body, hydrodynamics, thrusters and control of the simulated BlueROV2 Heavy.

    Attributes
    ----------
    mass : float, default=13.5
        kg (von Benzon Table A1).
    inertia : (3,) float, default=(0.26, 0.23, 0.37)
        Principal moments about the CG, kg·m² (body axes).
    displaced_volume : float, default=0.0134
        m³. With ``water_density`` = 1000 kg/m³ the buoyancy is 131.5 N
        against a weight of 132.4 N: the identified vehicle is 0.98 N heavy.
    water_density : float, default=1000.0
        kg/m³ (fresh water, as von Benzon's tank).
    gravity : float, default=9.81
        m/s².
    center_of_buoyancy : (3,) float, default=(0, 0, 0.01)
        CB relative to the CG, body FLU, m.
    added_mass : (6,) float
        Magnitudes of X_u̇, Y_v̇, Z_ẇ (kg) and K_ṗ, M_q̇, N_ṙ (kg·m²).
    linear_damping : (6,) float
        Magnitudes of X_u, Y_v, Z_w (N·s/m) and K_p, M_q, N_r (N·m·s/rad).
    quadratic_damping : (6,) float
        Magnitudes of X_u|u|, … (N·s²/m², N·m·s²/rad²).
    thrust_curve : (5,) float
        Coefficients of V⁹, V⁷, V⁵, V³, V in the T200 thrust (N) against the
        normalised input V ∈ [−1, 1] (von Benzon eq. 18: −140.3 V⁹ + 389.9 V⁷
        − 404.1 V⁵ + 176 V³ + 8.9 V; 30.4 N at V = 1; odd, so reverse thrust
        equals forward thrust).
    thrust_scale : float, default=1.0
        Multiplies the curve (e.g. ≈1.7 for a T200 at 16 V, 51 N, which gives
        the ~1 m/s surge of the paper's Table I; at 1.0 the top surge speed is
        0.73 m/s).
    physics_hz : int, default=360
        Physics rate, Hz (≥ 200).
    stabilize : bool, default=True
        Hold roll and pitch level with the thrusters (ArduSub's STABILIZE
        mode); the pilot commands surge, sway, heave and yaw only.
    stabilize_kp, stabilize_kd : float
        Gains of that hold: torque = −kp·angle − kd·rate (N·m/rad, N·m·s/rad).
    yaw_mode : {"rate", "manual"}, default="rate"
        With ``stabilize``: "rate" turns the yaw stick into a yaw-rate
        command with heading hold when it is centred (ArduSub STABILIZE /
        DEPTH HOLD, ``ArduSub/mode_stabilize.cpp``); "manual" passes it to
        the thruster mix as a yaw torque (ArduSub MANUAL), as does
        ``stabilize=False``. See :mod:`sim.vehicle.yaw_control`.
    max_yaw_rate_deg_s : float, default=151.875
        Yaw rate of a full yaw stick in rate mode, °/s: ArduSub's
        ``get_pilot_desired_yaw_rate`` = stick (±4500 cdeg) × ``ACRO_YAW_P``
        (default 3.375, ``ArduSub/config.h``), at joystick gain 1 (the
        simulator's full stick is full thrust on every axis).
    yaw_deadband : float, default=0.0
        Stick magnitude treated as centred (then heading hold); the rest of
        the range is rescaled to [0, 1] as ArduPilot's
        ``pwm_to_angle_dz_trim`` does.
    yaw_angle_p : float, default=4.5
        Heading-error gain of the hold, 1/s: rate target = command rate +
        ``yaw_angle_p`` × heading error (ArduPilot's angle-controller P,
        ``AC_ATTITUDE_CONTROL_ANGLE_P`` = 4.5, ``AC_AttitudeControl.h``).
    yaw_rate_kp : float, default=12.0
        Rate gain, N·m·s/rad: yaw torque = kp × (rate target − r). With
        I_z + N_ṙ = 0.592 kg·m² the hold is critically damped (ζ ≈ 1.06,
        ω_n ≈ 9.5 rad/s) and the rate loop's time constant is 0.05 s.
    yaw_error_max_deg : float, default=30.0
        Largest heading error the hold keeps, °: beyond it the target is
        dragged along (anti-windup while the thrusters saturate).
    friction : float, default=0.3
        Sliding friction of hull–facility contacts.
    hull_size : (3,) float, default=(0.457, 0.575, 0.254)
        Collision box L × W × H, m (BlueROV2 frame, Blue Robotics technical
        details; the Heavy retrofit keeps it).
    """

    mass: float = Field(13.5, gt=0)
    inertia: Vec3 = (0.26, 0.23, 0.37)
    displaced_volume: float = Field(0.0134, gt=0)
    water_density: float = Field(1000.0, gt=0)
    gravity: float = Field(9.81, ge=0)
    center_of_buoyancy: Vec3 = (0.0, 0.0, 0.01)
    added_mass: Vec6 = (6.36, 7.12, 18.68, 0.189, 0.135, 0.222)
    linear_damping: Vec6 = (13.7, 0.0, 33.0, 0.0, 0.8, 0.0)
    quadratic_damping: Vec6 = (141.0, 217.0, 190.0, 1.19, 0.47, 1.5)
    thrust_curve: tuple[float, float, float, float, float] = (-140.3, 389.9, -404.1, 176.0, 8.9)
    thrust_scale: float = Field(1.0, gt=0)
    physics_hz: int = Field(360, ge=200)
    stabilize: bool = True
    stabilize_kp: float = Field(15.0, ge=0)
    stabilize_kd: float = Field(3.0, ge=0)
    yaw_mode: Literal["rate", "manual"] = "rate"
    max_yaw_rate_deg_s: float = Field(151.875, gt=0)
    yaw_deadband: float = Field(0.0, ge=0, lt=1)
    yaw_angle_p: float = Field(4.5, ge=0)
    yaw_rate_kp: float = Field(12.0, gt=0)
    yaw_error_max_deg: float = Field(30.0, gt=0, le=180)
    friction: float = Field(0.3, ge=0)
    hull_size: Vec3 = (0.457, 0.575, 0.254)
