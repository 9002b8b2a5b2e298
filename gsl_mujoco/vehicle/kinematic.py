"""The paper's first-order vehicle, Eq. (dynamics): r_{k+1} = Pi_Omega(r_k + dt (u_safe + d_k)).

The wind does not move this vehicle: in the paper's model the only disturbance is the bounded d_k
(|d_k| <= d_max), drawn per world from its own seeded generator. The command is not clipped to
v_max here (Eq. (dynamics) does not clip; the policy and the RCBF produce u_safe).
"""
from __future__ import annotations

import mujoco
import numpy as np

from ..config import VehicleConfig
from .quadrotor import DroneModel, check_batch, world_indices


def project(positions: np.ndarray, cfg: VehicleConfig) -> np.ndarray:
    """Pi_Omega of Eq. (dynamics): clip x, y to the domain and z to the flight band [z_min, z_max]."""
    return np.clip(positions, cfg.lower, cfg.upper)


class DisturbanceStream:
    """d_k of Eq. (dynamics) for W worlds, each from its own seeded generator: uniform in the ball
    |d| <= d_max ("ball"), uniform on the sphere |d| = d_max ("sphere", the worst-case magnitude)
    or zero ("none"). Raw draws come in blocks per world, so world w's sequence depends on its
    seed alone (not on W) and a step costs no Python loop over worlds."""

    BLOCK = 256

    def __init__(self, nworld: int, d_max: float, mode: str):
        self.d_max, self.mode = d_max, mode
        self.rngs = [np.random.default_rng(w) for w in range(nworld)]
        self._raw = np.zeros((nworld, self.BLOCK, 4))
        self._k = np.full(nworld, self.BLOCK)

    def reseed(self, worlds, seeds) -> None:
        """Restart the streams of `worlds` from `seeds` (one int each)."""
        for w, s in zip(worlds, seeds):
            self.rngs[w] = np.random.default_rng(int(s))
            self._k[w] = self.BLOCK

    def __call__(self) -> np.ndarray:
        if self.mode == "none":
            return np.zeros((len(self.rngs), 3))
        for w in np.flatnonzero(self._k == self.BLOCK):
            self._raw[w] = self.rngs[w].random((self.BLOCK, 4))
            self._k[w] = 0
        u = self._raw[np.arange(len(self.rngs)), self._k]
        self._k += 1
        z = 2.0 * u[:, 2] - 1.0                          # uniform direction on the unit sphere
        phi = 2.0 * np.pi * u[:, 1]
        rho = np.sqrt(1.0 - z * z)
        direction = np.stack([rho * np.cos(phi), rho * np.sin(phi), z], axis=1)
        radius = self.d_max if self.mode == "sphere" else self.d_max * np.cbrt(u[:, 0])
        return direction * (radius if np.isscalar(radius) else radius[:, None])


class KinematicVehicle:
    """Eq. (dynamics) for W worlds. With a model, the pose is mirrored into `datas` for rendering."""

    def __init__(self, cfg: VehicleConfig, nworld: int, model: mujoco.MjModel | None = None):
        self.cfg, self.nworld, self.model = cfg, nworld, model
        self._pos = np.zeros((nworld, 3))
        self._vel = np.zeros((nworld, 3))
        self.last_disturbance = np.zeros((nworld, 3))   # d_k of the last step [m/s]
        self._disturbance = DisturbanceStream(nworld, cfg.d_max, cfg.disturbance)
        self._drone = DroneModel.from_model(model) if model is not None else None
        self.datas = [mujoco.MjData(model) for _ in range(nworld)] if model is not None else []
        self.reset(np.tile([cfg.domain[0] / 2, cfg.domain[1] / 2, cfg.z_min], (nworld, 1)))

    def reset(self, positions, seeds=None, worlds=None) -> np.ndarray:
        """Place worlds at Pi_Omega(positions) at rest and restart their d_k streams from seeds.

        positions (W,3) and seeds (W,) (default 0..W-1) cover all worlds; `worlds` (indices, default
        all) says which are reset, the others keep their state.
        """
        idx = world_indices(worlds, self.nworld)
        pos = check_batch("positions", positions, self.nworld)
        seeds = np.arange(self.nworld) if seeds is None else np.asarray(seeds)
        if seeds.shape != (self.nworld,):
            raise ValueError(f"seeds has shape {seeds.shape}, expected ({self.nworld},)")
        self._disturbance.reseed(idx, seeds[idx])
        self._pos[idx] = project(pos[idx], self.cfg)
        self._vel[idx] = 0.0
        self.last_disturbance[idx] = 0.0
        self.sync(self.datas)
        return self.position

    def step(self, u_cmd, wind=None, dt: float | None = None) -> np.ndarray:
        """Eq. (dynamics) for one step of dt (default cfg.dt); `wind` is ignored (paper's model)."""
        u = check_batch("u_cmd", u_cmd, self.nworld)
        dt = self.cfg.dt if dt is None else float(dt)
        if not dt > 0:
            raise ValueError(f"dt = {dt!r} must be positive")
        d = self._disturbance()
        new = project(self._pos + dt * (u + d), self.cfg)
        self._vel = (new - self._pos) / dt
        self._pos = new
        self.last_disturbance = d
        self.sync(self.datas)
        return self.position

    @property
    def position(self) -> np.ndarray:
        return self._pos.copy()

    @property
    def velocity(self) -> np.ndarray:
        """Realised velocity of the last step, (r_{k+1} - r_k) / dt (after the projection)."""
        return self._vel.copy()

    @property
    def attitude(self) -> np.ndarray:
        """Identity quaternions (w, x, y, z): a point mass has no attitude."""
        return np.tile([1.0, 0.0, 0.0, 0.0], (self.nworld, 1))

    def host_data(self, world: int = 0) -> mujoco.MjData:
        if self.model is None:
            raise ValueError("host_data needs the vehicle to be made with model = a scene with the drone")
        return self.datas[world]

    def sync(self, data_list) -> None:
        """Write each world's pose (level) and velocity into data_list[w] and run mj_forward."""
        if self.model is None:
            return
        a, v = self._drone.qpos, self._drone.dof
        for w, d in enumerate(data_list):
            d.qpos[a:a + 7] = (*self._pos[w], 1.0, 0.0, 0.0, 0.0)
            d.qvel[v:v + 6] = (*self._vel[w], 0.0, 0.0, 0.0)
            mujoco.mj_forward(self.model, d)
