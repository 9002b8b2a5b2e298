"""Constants of the vehicle (paper IV-A-3) and the quadrotor with its velocity controller.

Each default names its source: paper, sim (authors' simulator) or ours (with the reason).
"""
from __future__ import annotations

from dataclasses import dataclass

from ._validate import ConfigError, check_choice, check_positive, check_range, check_vector

__all__ = ["VehicleConfig", "VEHICLE_KINDS", "VEHICLE_BACKENDS", "DISTURBANCE_MODES"]

VEHICLE_KINDS = ("kinematic", "quadrotor")
VEHICLE_BACKENDS = ("mujoco", "mujoco_warp")
# How d_k of Eq. (dynamics) is drawn: uniform in the ball |d| <= d_max, uniform on its boundary
# sphere |d| = d_max (the worst-case magnitude, for tests of the robust CBF), or zero.
DISTURBANCE_MODES = ("ball", "sphere", "none")


@dataclass(frozen=True)
class VehicleConfig:
    """The vehicle: kinematic Eq. (dynamics) or the MuJoCo quadrotor. Lengths m, times s, masses kg."""

    kind: str = "kinematic"                  # "kinematic" (paper's model) | "quadrotor" (ours)
    backend: str = "mujoco"                  # quadrotor only: "mujoco" (CPU) | "mujoco_warp" (ours)
    device: str = "cpu"                      # Warp device of the mujoco_warp backend (ours)

    # --- the paper's first-order model, Eq. (dynamics) ---
    v_max: float = 8.0                       # speed limit of the velocity command [m/s] (paper V-A)
    dt: float = 0.1                          # control step Delta t [s] (paper V-A)
    domain: tuple = (256.0, 128.0, 128.0)    # Omega = [0, L_x] x [0, L_y] x [0, L_z] [m] (paper V-A)
    z_min: float = 4.0                       # flight band lower edge [m] (paper V-A)
    z_max: float = 60.0                      # flight band upper edge [m] (paper V-A)
    d_max: float = 0.05                      # disturbance bound |d_k| <= d_max [m/s] (sim)
    disturbance: str = "ball"                # how d_k is drawn, see DISTURBANCE_MODES (ours)

    # --- quadrotor physics (models/quadrotor.xml holds mass, inertia, rotors) ---
    # 200 Hz: a typical attitude-loop rate of flight controllers, and 20 steps per control step
    # keep the 0.03 s motor lag and the ~12 rad/s attitude loop well resolved (ours).
    physics_dt: float = 0.005                # [s]
    # Aerodynamic drag on the air-relative velocity v_rel = v - wind:
    #   F = -(c_lin + c_quad |v_rel|) v_rel.
    # c_lin: rotor induced drag / blade flapping, which is linear in airspeed for multirotors
    # (Mahony, Kumar & Corke, IEEE RAM 2012); 0.35 N s/m is of the order identified for 1-2 kg
    # quadrotors (ours). c_quad: parasitic drag of the airframe 0.5 rho C_D A with
    # rho = 1.225 kg/m^3, C_D A ~ 0.04 m^2 (ours).
    drag_linear: float = 0.35                # c_lin [N s/m]
    drag_quadratic: float = 0.025            # c_quad [N s^2/m^2]

    # --- cascaded velocity controller (ours, tuned on models/quadrotor.xml, see docs/vehicle.md) ---
    vel_kp_xy: float = 3.0                   # velocity P gain, horizontal [1/s]
    vel_kp_z: float = 4.0                    # velocity P gain, vertical [1/s]
    vel_ki_xy: float = 1.0                   # velocity I gain, horizontal [1/s^2]
    vel_ki_z: float = 1.5                    # velocity I gain, vertical [1/s^2]
    integral: bool = True                    # integral action on (off: wind gives a steady drift)
    integral_limit: float = 3.0              # anti-windup clamp of the I term per axis [m/s^2]
    # Integral separation: integrate an axis only while |error| < integral_band, so that command
    # steps (errors of metres per second) do not wind up the I term and overshoot, while the
    # small steady errors that wind leaves are still integrated away.
    integral_band: float = 1.0               # [m/s]
    drag_feedforward: bool = True            # cancel the drag of the ground velocity (still-air model)
    max_tilt_deg: float = 35.0               # tilt limit of the thrust vector [deg]
    min_accel_z: float = -6.0                # lowest commanded vertical acceleration [m/s^2]
    att_kp: float = 150.0                    # roll/pitch attitude P gain [1/s^2] (omega_n ~ 12 rad/s)
    att_kd: float = 20.0                     # roll/pitch rate D gain [1/s] (zeta ~ 0.8)
    yaw_kp: float = 30.0                     # yaw attitude P gain [1/s^2]
    yaw_kd: float = 10.0                     # yaw rate D gain [1/s]

    def __post_init__(self):
        check_choice("kind", self.kind, VEHICLE_KINDS)
        check_choice("backend", self.backend, VEHICLE_BACKENDS)
        if not (self.device == "cpu" or str(self.device).startswith("cuda")):
            raise ConfigError(f"device = {self.device!r} is not one of ['cpu', 'cuda', 'cuda:N']")
        check_positive("v_max", self.v_max)
        check_positive("dt", self.dt)
        check_vector("domain", self.domain, 3)
        for i, v in enumerate(self.domain):
            check_positive(f"domain[{i}]", v)
        check_range("z_min", self.z_min, 0.0, self.domain[2])
        check_range("z_max", self.z_max, self.z_min, self.domain[2], lo_open=True)
        check_range("d_max", self.d_max, 0.0)
        check_choice("disturbance", self.disturbance, DISTURBANCE_MODES)
        check_range("physics_dt", self.physics_dt, 0.0, self.dt, lo_open=True)
        ratio = self.dt / self.physics_dt
        if abs(ratio - round(ratio)) > 1e-9 * ratio:
            raise ConfigError(f"physics_dt = {self.physics_dt!r} must divide dt = {self.dt!r} "
                              f"into an integer number of physics steps (ratio {ratio:g})")
        for name in ("drag_linear", "drag_quadratic", "vel_ki_xy", "vel_ki_z", "integral_limit",
                     "integral_band"):
            check_range(name, getattr(self, name), 0.0)
        for name in ("vel_kp_xy", "vel_kp_z", "att_kp", "att_kd", "yaw_kp", "yaw_kd"):
            check_positive(name, getattr(self, name))
        check_range("max_tilt_deg", self.max_tilt_deg, 0.0, 80.0, lo_open=True)
        check_range("min_accel_z", self.min_accel_z, -9.0, 0.0)

    @property
    def substeps(self) -> int:
        """Physics steps per control step."""
        return int(round(self.dt / self.physics_dt))

    @property
    def lower(self) -> tuple:
        """Lower corner of Omega with the flight band: (0, 0, z_min)."""
        return (0.0, 0.0, self.z_min)

    @property
    def upper(self) -> tuple:
        """Upper corner of Omega with the flight band: (L_x, L_y, z_max)."""
        return (float(self.domain[0]), float(self.domain[1]), self.z_max)
