"""The MJCF quadrotor in MuJoCo (CPU, one MjData per world) flown by a cascaded velocity controller.

One control step of ``dt`` runs ``cfg.substeps`` physics steps; at each the controller maps the
velocity command to rotor thrusts and the aerodynamic drag of the local wind is applied through
``xfrc_applied``. The disturbance of Eq. (dynamics) is physical here (wind and drag), not d_k.
"""
from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from ..config import ConfigError, VehicleConfig
from ..config._validate import check_array

ROTORS = ("rotor0", "rotor1", "rotor2", "rotor3")
THRUSTS = ("thrust0", "thrust1", "thrust2", "thrust3")


def check_batch(name: str, value, nworld: int, width: int = 3) -> np.ndarray:
    """`value` as float64 (nworld, width), finite; else a ConfigError (a ValueError) naming it."""
    return check_array(name, value, (nworld, width), np.float64)


def world_indices(worlds, nworld: int) -> np.ndarray:
    """The world indices `worlds` (None: all) as a checked int array."""
    if worlds is None:
        return np.arange(nworld)
    idx = np.atleast_1d(np.asarray(worlds))
    if idx.dtype == bool:
        if idx.shape != (nworld,):
            raise ValueError(f"worlds mask has shape {idx.shape}, expected ({nworld},)")
        return np.flatnonzero(idx)
    if idx.ndim != 1 or not np.issubdtype(idx.dtype, np.integer) or np.any((idx < 0) | (idx >= nworld)):
        raise ValueError(f"worlds = {np.asarray(worlds).tolist()} must be indices in [0, {nworld - 1}]")
    return idx


def control_substeps(cfg: VehicleConfig, dt: float | None) -> int:
    """Physics steps in a control step of `dt` (default cfg.dt); dt must be a multiple of physics_dt."""
    dt = cfg.dt if dt is None else float(dt)
    n = dt / cfg.physics_dt
    if dt <= 0 or abs(n - round(n)) > 1e-9 * max(n, 1.0):
        raise ValueError(f"dt = {dt!r} must be a positive multiple of physics_dt = {cfg.physics_dt!r}")
    return int(round(n))


@dataclass(frozen=True)
class DroneModel:
    """Indices and physical constants of the drone read off a compiled scene (nothing duplicated)."""

    body: int                 # body id of "drone"
    qpos: int                 # qpos address of the freejoint "drone_root" (x, y, z, qw, qx, qy, qz)
    dof: int                  # dof address (vx, vy, vz world; wx, wy, wz body frame)
    ctrl: np.ndarray          # actuator ids of thrust0..3
    act: np.ndarray           # activation addresses of thrust0..3 (-1 without motor lag)
    mass: float               # [kg] of the drone subtree
    inertia: np.ndarray       # (3, 3) about the centre of mass, body frame [kg m^2]
    gravity: float            # |g| [m/s^2]
    thrust_max: np.ndarray    # (4,) upper ctrl limit of each rotor [N]
    mixer: np.ndarray         # (4, 4) inverse allocation: rotor thrusts = mixer @ (T, tau_x, tau_y, tau_z)

    @classmethod
    def from_model(cls, model: mujoco.MjModel) -> "DroneModel":
        def need(objtype, name, what):
            i = mujoco.mj_name2id(model, objtype, name)
            if i < 0:
                raise ConfigError(f"model has no {what} named {name!r}; include models/quadrotor.xml")
            return i

        body = need(mujoco.mjtObj.mjOBJ_BODY, "drone", "body")
        joint = need(mujoco.mjtObj.mjOBJ_JOINT, "drone_root", "joint")
        if model.jnt_type[joint] != mujoco.mjtJoint.mjJNT_FREE:
            raise ConfigError("joint 'drone_root' must be a freejoint")
        ctrl = np.array([need(mujoco.mjtObj.mjOBJ_ACTUATOR, n, "actuator") for n in THRUSTS])
        sites = [need(mujoco.mjtObj.mjOBJ_SITE, n, "site") for n in ROTORS]
        need(mujoco.mjtObj.mjOBJ_SITE, "imu", "site")
        if not np.all(model.actuator_ctrllimited[ctrl]):
            raise ConfigError("actuators thrust0..3 must have ctrllimited='true' (rotor thrust limits)")
        # Allocation, Eq. of the rotor geometry: rotor i at p_i (relative to the centre of mass)
        # pushes f_i along body z: tau = p_i x (0, 0, f_i) + gear_yaw_i f_i e_z.
        com = model.body_ipos[body]
        alloc = np.zeros((4, 4))
        for i, (a, s) in enumerate(zip(ctrl, sites)):
            if model.site_bodyid[s] != body:
                raise ConfigError(f"site {ROTORS[i]!r} must be on body 'drone'")
            z_axis = np.zeros(9)
            mujoco.mju_quat2Mat(z_axis, model.site_quat[s])
            gear = model.actuator_gear[a]
            if not np.allclose(z_axis.reshape(3, 3)[:, 2], (0, 0, 1)) or not np.allclose(gear[:5], (0, 0, 1, 0, 0)):
                raise ConfigError(f"actuator {THRUSTS[i]!r} must push along body z (gear '0 0 1 0 0 k')")
            x, y = model.site_pos[s][:2] - com[:2]
            alloc[:, i] = (1.0, y, -x, gear[5])
        if abs(np.linalg.det(alloc)) < 1e-9:
            raise ConfigError("rotor geometry gives a singular allocation matrix")
        rot = np.zeros(9)
        mujoco.mju_quat2Mat(rot, model.body_iquat[body])
        rot = rot.reshape(3, 3)
        return cls(
            body=body, qpos=int(model.jnt_qposadr[joint]), dof=int(model.jnt_dofadr[joint]),
            ctrl=ctrl, act=np.array([model.actuator_actadr[a] for a in ctrl]),
            mass=float(model.body_subtreemass[body]),
            inertia=rot @ np.diag(model.body_inertia[body]) @ rot.T,
            gravity=float(np.linalg.norm(model.opt.gravity)),
            thrust_max=model.actuator_ctrlrange[ctrl, 1].copy(),
            mixer=np.linalg.inv(alloc))

    @property
    def hover_thrusts(self) -> np.ndarray:
        """(4,) rotor thrusts that hold the drone level at rest [N]."""
        return self.mixer @ np.array([self.mass * self.gravity, 0.0, 0.0, 0.0])


def quat_to_mat(q: np.ndarray) -> np.ndarray:
    """(W, 4) unit quaternions (w, x, y, z) -> (W, 3, 3) rotation matrices body -> world."""
    w, x, y, z = q[:, 0], q[:, 1], q[:, 2], q[:, 3]
    return np.stack([
        np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], -1),
        np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], -1),
        np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1)], -2)


def drag_force(cfg: VehicleConfig, velocity: np.ndarray, wind: np.ndarray) -> np.ndarray:
    """Aerodynamic drag F = -(c_lin + c_quad |v - w|)(v - w) on the air-relative velocity, (W, 3) [N]."""
    rel = velocity - wind
    speed = np.linalg.norm(rel, axis=-1, keepdims=True)
    return -(cfg.drag_linear + cfg.drag_quadratic * speed) * rel


class CascadedController:
    """Velocity command -> rotor thrusts, batched over worlds (float64 reference implementation).

    1. a_des = K_p (v_c - v) + K_i int(v_c - v) dt           (PI)
    2. F = m (a_des + g e_z) - F_drag(v, wind = 0)          (gravity + still-air drag feed-forward)
       tilt of F limited to max_tilt; a_des,z >= min_accel_z; the integral is frozen on the axes
       whose demand is limited or whose error exceeds integral_band (integral separation: steps
       do not wind it up), and clamped to +-integral_limit
    3. R_d from b3 = F/|F| and yaw 0; collective T = F . b3(R)
    4. tau = J (-K_R e_R - K_w omega) + omega x J omega,  e_R = vee(R_d^T R - R^T R_d) / 2
    5. rotor thrusts f = mixer (T, tau), clipped to [0, thrust_max]
    """

    def __init__(self, cfg: VehicleConfig, drone: DroneModel, nworld: int):
        self.cfg, self.drone, self.nworld = cfg, drone, nworld
        self.kp = np.array([cfg.vel_kp_xy, cfg.vel_kp_xy, cfg.vel_kp_z])
        self.ki = np.array([cfg.vel_ki_xy, cfg.vel_ki_xy, cfg.vel_ki_z]) * cfg.integral
        self.k_att = np.array([cfg.att_kp, cfg.att_kp, cfg.yaw_kp])
        self.k_rate = np.array([cfg.att_kd, cfg.att_kd, cfg.yaw_kd])
        self.tan_tilt = np.tan(np.radians(cfg.max_tilt_deg))
        self.integral = np.zeros((nworld, 3))   # K_i int e dt, the I term itself [m/s^2]

    def __call__(self, v_cmd, vel, quat, omega, dt) -> np.ndarray:
        """(W,3) command, (W,3) world velocity, (W,4) quaternion, (W,3) body rates -> (W,4) thrusts."""
        cfg, drone = self.cfg, self.drone
        err = v_cmd - vel
        acc = self.kp * err + self.integral
        floor_z = acc[:, 2] < cfg.min_accel_z
        acc[:, 2] = np.maximum(acc[:, 2], cfg.min_accel_z)
        force = drone.mass * (acc + np.array([0.0, 0.0, drone.gravity]))
        if cfg.drag_feedforward:
            force -= drag_force(cfg, vel, np.zeros_like(vel))
        horiz = np.linalg.norm(force[:, :2], axis=1)
        cap = force[:, 2] * self.tan_tilt
        tilted = horiz > cap
        force[:, :2] *= np.where(tilted, cap / np.maximum(horiz, 1e-12), 1.0)[:, None]
        # Anti-windup: integrate only while the demand is not limited and the error is small.
        free = np.stack([~tilted, ~tilted, ~floor_z], axis=1) & (np.abs(err) < cfg.integral_band)
        lim = cfg.integral_limit
        self.integral = np.clip(self.integral + free * self.ki * err * dt, -lim, lim)

        rot = quat_to_mat(quat)
        b3 = force / np.linalg.norm(force, axis=1, keepdims=True)
        b2 = np.cross(b3, np.array([1.0, 0.0, 0.0]))
        b2 /= np.linalg.norm(b2, axis=1, keepdims=True)
        rot_d = np.stack([np.cross(b2, b3), b2, b3], axis=-1)
        m = np.einsum("wji,wjk->wik", rot_d, rot) - np.einsum("wji,wjk->wik", rot, rot_d)
        e_r = 0.5 * np.stack([m[:, 2, 1], m[:, 0, 2], m[:, 1, 0]], axis=-1)
        collective = np.einsum("wi,wi->w", force, rot[:, :, 2])
        j = drone.inertia
        torque = (-self.k_att * e_r - self.k_rate * omega) @ j.T + np.cross(omega, omega @ j.T)
        thrusts = np.concatenate([collective[:, None], torque], axis=1) @ drone.mixer.T
        return np.clip(thrusts, 0.0, drone.thrust_max)


class QuadrotorVehicle:
    """The quadrotor of models/quadrotor.xml in MuJoCo, one MjData per world (`datas`)."""

    def __init__(self, cfg: VehicleConfig, nworld: int, model: mujoco.MjModel):
        if model is None:
            raise ConfigError("kind = 'quadrotor' needs model = a compiled MjModel of a scene with the drone")
        self.cfg, self.nworld, self.model = cfg, nworld, model
        model.opt.timestep = cfg.physics_dt      # the vehicle owns the physics rate
        self.drone = DroneModel.from_model(model)
        self.controller = CascadedController(cfg, self.drone, nworld)
        self.datas = [mujoco.MjData(model) for _ in range(nworld)]
        self.reset(np.tile([cfg.domain[0] / 2, cfg.domain[1] / 2, cfg.z_min], (nworld, 1)))

    def reset(self, positions, seeds=None, worlds=None) -> np.ndarray:
        """Hover at rest, level, at `positions` (W,3); motors spun up to the hover thrust.

        `worlds` (indices, default all) says which worlds are reset; the others keep their state.
        The quadrotor is deterministic: `seeds` is accepted for the common interface and unused.
        """
        pos = check_batch("positions", positions, self.nworld)
        idx = world_indices(worlds, self.nworld)
        dr = self.drone
        for w in idx:
            d = self.datas[w]
            mujoco.mj_resetData(self.model, d)
            d.qpos[dr.qpos:dr.qpos + 7] = (*pos[w], 1.0, 0.0, 0.0, 0.0)
            d.ctrl[dr.ctrl] = dr.hover_thrusts
            d.act[dr.act[dr.act >= 0]] = dr.hover_thrusts[dr.act >= 0]
            mujoco.mj_forward(self.model, d)
        self.controller.integral[idx] = 0.0
        return self.position

    def step(self, u_cmd, wind, dt: float | None = None) -> np.ndarray:
        """One control step: fly the command (clipped to v_max) in the local wind (None: still air) -> (W,3)."""
        n = control_substeps(self.cfg, dt)
        cmd = clip_speed(check_batch("u_cmd", u_cmd, self.nworld), self.cfg.v_max)
        wind = np.zeros((self.nworld, 3)) if wind is None else check_batch("wind", wind, self.nworld)
        dr, h = self.drone, self.cfg.physics_dt
        for _ in range(n):
            qpos = np.array([d.qpos[dr.qpos:dr.qpos + 7] for d in self.datas])
            qvel = np.array([d.qvel[dr.dof:dr.dof + 6] for d in self.datas])
            thrusts = self.controller(cmd, qvel[:, :3], qpos[:, 3:], qvel[:, 3:], h)
            drag = drag_force(self.cfg, qvel[:, :3], wind)
            for w, d in enumerate(self.datas):
                d.ctrl[dr.ctrl] = thrusts[w]
                d.xfrc_applied[dr.body, :3] = drag[w]
                mujoco.mj_step(self.model, d)
        return self.position

    @property
    def position(self) -> np.ndarray:
        return np.array([d.qpos[self.drone.qpos:self.drone.qpos + 3] for d in self.datas])

    @property
    def velocity(self) -> np.ndarray:
        return np.array([d.qvel[self.drone.dof:self.drone.dof + 3] for d in self.datas])

    @property
    def attitude(self) -> np.ndarray:
        """(W, 4) quaternions (w, x, y, z), body -> world."""
        return np.array([d.qpos[self.drone.qpos + 3:self.drone.qpos + 7] for d in self.datas])

    @property
    def body_rates(self) -> np.ndarray:
        """(W, 3) angular velocity in the body frame [rad/s]."""
        return np.array([d.qvel[self.drone.dof + 3:self.drone.dof + 6] for d in self.datas])

    def host_data(self, world: int = 0) -> mujoco.MjData:
        return self.datas[world]

    def sync(self, data_list) -> None:
        """Copy each world's state into data_list[w] (same model) and run mj_forward."""
        for src, dst in zip(self.datas, data_list):
            dst.qpos[:], dst.qvel[:], dst.act[:], dst.ctrl[:] = src.qpos, src.qvel, src.act, src.ctrl
            mujoco.mj_forward(self.model, dst)


def clip_speed(u: np.ndarray, v_max: float) -> np.ndarray:
    """Scale each row of (W,3) down to speed <= v_max, keeping its direction."""
    speed = np.linalg.norm(u, axis=1, keepdims=True)
    return u * np.minimum(1.0, v_max / np.maximum(speed, 1e-12))
