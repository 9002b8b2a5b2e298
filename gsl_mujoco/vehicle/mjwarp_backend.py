"""The quadrotor of quadrotor.py on MuJoCo Warp: all worlds in one batched mjw.Data, on 'cpu' or 'cuda'.

The cascaded controller and the drag are one Warp kernel (`_control`) that reads qpos/qvel and
writes ctrl and xfrc_applied on the device, mirroring quadrotor.CascadedController line by line
(float32 here, float64 there). Per control step only the (W,3) command and wind go to the device
and the (W,3) positions come back; on CUDA the substep loop is captured once as a CUDA graph.
"""
from __future__ import annotations

import math

import mujoco
import numpy as np
import warp as wp

from ..config import ConfigError, VehicleConfig
from ..warp_util import init_warp, resolve_device
from .quadrotor import DroneModel, check_batch, control_substeps, world_indices


@wp.struct
class _Params:
    qadr: int
    dadr: int
    body: int
    ctrl: wp.vec4i
    mass: float
    gravity: float
    inertia: wp.mat33
    mixer: wp.mat44
    thrust_max: wp.vec4
    kp: wp.vec3
    ki: wp.vec3
    k_att: wp.vec3
    k_rate: wp.vec3
    tan_tilt: float
    min_accel_z: float
    integral_limit: float
    integral_band: float
    drag_lin: float
    drag_quad: float
    feedforward: int
    v_max: float
    h: float


@wp.func
def _drag(p: _Params, rel: wp.vec3) -> wp.vec3:
    return -(p.drag_lin + p.drag_quad * wp.length(rel)) * rel


@wp.func
def _rotation(qw: float, qx: float, qy: float, qz: float) -> wp.mat33:
    return wp.mat33(
        1.0 - 2.0 * (qy * qy + qz * qz), 2.0 * (qx * qy - qw * qz), 2.0 * (qx * qz + qw * qy),
        2.0 * (qx * qy + qw * qz), 1.0 - 2.0 * (qx * qx + qz * qz), 2.0 * (qy * qz - qw * qx),
        2.0 * (qx * qz - qw * qy), 2.0 * (qy * qz + qw * qx), 1.0 - 2.0 * (qx * qx + qy * qy))


@wp.func
def _gate(free: bool, e: float, band: float) -> float:
    if free and wp.abs(e) < band:
        return 1.0
    return 0.0


@wp.kernel
def _control(p: _Params, cmd_in: wp.array(dtype=wp.vec3), wind_in: wp.array(dtype=wp.vec3),
             qpos: wp.array2d(dtype=float), qvel: wp.array2d(dtype=float),
             integral: wp.array(dtype=wp.vec3), ctrl: wp.array2d(dtype=float),
             xfrc: wp.array2d(dtype=wp.spatial_vector)):
    """quadrotor.CascadedController + drag_force for world tid (see there for the equations)."""
    w = wp.tid()
    cmd = cmd_in[w]
    speed = wp.length(cmd)
    if speed > p.v_max:
        cmd = cmd * (p.v_max / speed)
    a, b = p.qadr, p.dadr
    vel = wp.vec3(qvel[w, b], qvel[w, b + 1], qvel[w, b + 2])
    omega = wp.vec3(qvel[w, b + 3], qvel[w, b + 4], qvel[w, b + 5])
    rot = _rotation(qpos[w, a + 3], qpos[w, a + 4], qpos[w, a + 5], qpos[w, a + 6])

    err = cmd - vel
    acc = wp.cw_mul(p.kp, err) + integral[w]
    floor_z = acc[2] < p.min_accel_z
    if floor_z:
        acc[2] = p.min_accel_z
    force = p.mass * (acc + wp.vec3(0.0, 0.0, p.gravity))
    if p.feedforward != 0:
        force = force - _drag(p, vel)
    horiz = wp.sqrt(force[0] * force[0] + force[1] * force[1])
    cap = force[2] * p.tan_tilt
    tilted = horiz > cap
    if tilted:
        s = cap / wp.max(horiz, 1e-12)
        force[0] = force[0] * s
        force[1] = force[1] * s
    gate = wp.vec3(_gate(not tilted, err[0], p.integral_band), _gate(not tilted, err[1], p.integral_band),
                   _gate(not floor_z, err[2], p.integral_band))
    lim = p.integral_limit
    i_new = integral[w] + p.h * wp.cw_mul(gate, wp.cw_mul(p.ki, err))
    integral[w] = wp.vec3(wp.clamp(i_new[0], -lim, lim), wp.clamp(i_new[1], -lim, lim),
                          wp.clamp(i_new[2], -lim, lim))

    b3 = wp.normalize(force)
    b2 = wp.normalize(wp.cross(b3, wp.vec3(1.0, 0.0, 0.0)))
    rot_d = wp.matrix_from_cols(wp.cross(b2, b3), b2, b3)
    m = wp.transpose(rot_d) * rot - wp.transpose(rot) * rot_d
    e_r = 0.5 * wp.vec3(m[2, 1], m[0, 2], m[1, 0])
    collective = wp.dot(force, wp.vec3(rot[0, 2], rot[1, 2], rot[2, 2]))
    torque = p.inertia * (-wp.cw_mul(p.k_att, e_r) - wp.cw_mul(p.k_rate, omega)) \
        + wp.cross(omega, p.inertia * omega)
    f = p.mixer * wp.vec4(collective, torque[0], torque[1], torque[2])
    for i in range(4):
        ctrl[w, p.ctrl[i]] = wp.clamp(f[i], 0.0, p.thrust_max[i])
    drag = _drag(p, vel - wind_in[w])
    xfrc[w, p.body] = wp.spatial_vector(drag[0], drag[1], drag[2], 0.0, 0.0, 0.0)


@wp.kernel
def _read_state(qadr: int, dadr: int, qpos: wp.array2d(dtype=float), qvel: wp.array2d(dtype=float),
                pos: wp.array(dtype=wp.vec3), vel: wp.array(dtype=wp.vec3), quat: wp.array(dtype=wp.vec4)):
    w = wp.tid()
    pos[w] = wp.vec3(qpos[w, qadr], qpos[w, qadr + 1], qpos[w, qadr + 2])
    vel[w] = wp.vec3(qvel[w, dadr], qvel[w, dadr + 1], qvel[w, dadr + 2])
    quat[w] = wp.vec4(qpos[w, qadr + 3], qpos[w, qadr + 4], qpos[w, qadr + 5], qpos[w, qadr + 6])


def _params(cfg: VehicleConfig, drone: DroneModel) -> _Params:
    p = _Params()
    p.qadr, p.dadr, p.body = drone.qpos, drone.dof, drone.body
    p.ctrl = wp.vec4i(*[int(i) for i in drone.ctrl])
    p.mass, p.gravity = drone.mass, drone.gravity
    p.inertia = wp.mat33(*drone.inertia.ravel().tolist())
    p.mixer = wp.mat44(*drone.mixer.ravel().tolist())
    p.thrust_max = wp.vec4(*drone.thrust_max.tolist())
    p.kp = wp.vec3(cfg.vel_kp_xy, cfg.vel_kp_xy, cfg.vel_kp_z)
    on = float(cfg.integral)
    p.ki = wp.vec3(cfg.vel_ki_xy * on, cfg.vel_ki_xy * on, cfg.vel_ki_z * on)
    p.k_att = wp.vec3(cfg.att_kp, cfg.att_kp, cfg.yaw_kp)
    p.k_rate = wp.vec3(cfg.att_kd, cfg.att_kd, cfg.yaw_kd)
    p.tan_tilt = math.tan(math.radians(cfg.max_tilt_deg))
    p.min_accel_z, p.integral_limit, p.integral_band = cfg.min_accel_z, cfg.integral_limit, cfg.integral_band
    p.drag_lin, p.drag_quad = cfg.drag_linear, cfg.drag_quadratic
    p.feedforward = int(cfg.drag_feedforward)
    p.v_max, p.h = cfg.v_max, cfg.physics_dt
    return p


class MjWarpQuadrotor:
    """The quadrotor for W worlds in one MuJoCo Warp Data on `cfg.device`."""

    def __init__(self, cfg: VehicleConfig, nworld: int, model: mujoco.MjModel):
        if model is None:
            raise ConfigError("backend = 'mujoco_warp' needs model = a compiled MjModel of a scene with the drone")
        import mujoco_warp as mjw

        init_warp()
        self._mjw = mjw
        self.cfg, self.nworld, self.model = cfg, nworld, model
        self.device = resolve_device(cfg.device)
        model.opt.timestep = cfg.physics_dt      # the vehicle owns the physics rate
        self.drone = DroneModel.from_model(model)
        self._host = mujoco.MjData(model)
        self._params = _params(cfg, self.drone)
        with wp.ScopedDevice(self.device):
            self.m = mjw.put_model(model)
            self.d = mjw.put_data(model, self._host, nworld=nworld)
            self._cmd = wp.zeros(nworld, dtype=wp.vec3)
            self._wind = wp.zeros(nworld, dtype=wp.vec3)
            self._integral = wp.zeros(nworld, dtype=wp.vec3)
            self._pos = wp.zeros(nworld, dtype=wp.vec3)
            self._vel = wp.zeros(nworld, dtype=wp.vec3)
            self._quat = wp.zeros(nworld, dtype=wp.vec4)
        self._graphs: dict = {}
        self.reset(np.tile([cfg.domain[0] / 2, cfg.domain[1] / 2, cfg.z_min], (nworld, 1)))

    def reset(self, positions, seeds=None, worlds=None) -> np.ndarray:
        """Hover at rest, level, at `positions` (W,3), for `worlds` (default all); `seeds` unused."""
        pos = check_batch("positions", positions, self.nworld)
        idx = world_indices(worlds, self.nworld)
        dr, h = self.drone, self._host
        mujoco.mj_resetData(self.model, h)
        h.ctrl[dr.ctrl] = dr.hover_thrusts
        h.act[dr.act[dr.act >= 0]] = dr.hover_thrusts[dr.act >= 0]
        mask = np.zeros(self.nworld, dtype=bool)
        mask[idx] = True
        # copies: on 'cpu', numpy() is a view of the memory that reset_data overwrites
        qpos, ctrl, act = (a.numpy().copy() for a in (self.d.qpos, self.d.ctrl, self.d.act))
        qpos[idx], ctrl[idx], act[idx] = h.qpos, h.ctrl, h.act
        qpos[idx, dr.qpos:dr.qpos + 7] = np.concatenate([pos[idx], np.tile([1.0, 0, 0, 0], (len(idx), 1))], 1)
        integral = self._integral.numpy().copy()
        integral[idx] = 0.0
        with wp.ScopedDevice(self.device):
            self._mjw.reset_data(self.m, self.d, reset=wp.array(mask, dtype=bool))
            self.d.qpos.assign(qpos)
            self.d.ctrl.assign(ctrl)
            self.d.act.assign(act)
            self._integral.assign(integral)
            self._mjw.forward(self.m, self.d)
        return self._read()

    def _substeps(self, n: int) -> None:
        for _ in range(n):
            wp.launch(_control, dim=self.nworld,
                      inputs=[self._params, self._cmd, self._wind, self.d.qpos, self.d.qvel, self._integral,
                              self.d.ctrl, self.d.xfrc_applied])
            self._mjw.step(self.m, self.d)

    def step(self, u_cmd, wind, dt: float | None = None) -> np.ndarray:
        """One control step for all worlds (command clipped to v_max on the device) -> positions (W,3)."""
        n = control_substeps(self.cfg, dt)
        self._cmd.assign(check_batch("u_cmd", u_cmd, self.nworld).astype(np.float32))
        wind = np.zeros((self.nworld, 3)) if wind is None else check_batch("wind", wind, self.nworld)
        self._wind.assign(wind.astype(np.float32))
        with wp.ScopedDevice(self.device):
            graph = self._graphs.get(n)
            if graph is not None:
                wp.capture_launch(graph)
            else:
                self._substeps(n)             # eager (this also compiles every kernel)
                if self.device != "cpu":      # record the same launches once for later replays
                    with wp.ScopedCapture() as capture:
                        self._substeps(n)
                    self._graphs[n] = capture.graph
        return self._read()

    def _read(self) -> np.ndarray:
        wp.launch(_read_state, dim=self.nworld, device=self.device,
                  inputs=[self.drone.qpos, self.drone.dof, self.d.qpos, self.d.qvel, self._pos, self._vel,
                          self._quat])
        self._position = self._pos.numpy().astype(np.float64)
        return self._position.copy()

    @property
    def position(self) -> np.ndarray:
        return self._position.copy()

    @property
    def velocity(self) -> np.ndarray:
        return self._vel.numpy().astype(np.float64)

    @property
    def attitude(self) -> np.ndarray:
        return self._quat.numpy().astype(np.float64)

    def host_data(self, world: int = 0) -> mujoco.MjData:
        """World `world` copied into a host MjData (qpos, qvel, act, ctrl) with mj_forward run on it."""
        if not 0 <= world < self.nworld:
            raise ValueError(f"world = {world!r} is outside [0, {self.nworld - 1}]")
        h = self._host
        h.qpos[:] = self.d.qpos.numpy()[world]
        h.qvel[:] = self.d.qvel.numpy()[world]
        h.act[:] = self.d.act.numpy()[world]
        h.ctrl[:] = self.d.ctrl.numpy()[world]
        mujoco.mj_forward(self.model, h)
        return h

    def sync(self, data_list) -> None:
        """Copy each world's state into data_list[w] (same model) and run mj_forward."""
        qpos, qvel, act = self.d.qpos.numpy(), self.d.qvel.numpy(), self.d.act.numpy()
        for w, dst in enumerate(data_list):
            dst.qpos[:], dst.qvel[:], dst.act[:] = qpos[w], qvel[w], act[w]
            mujoco.mj_forward(self.model, dst)
