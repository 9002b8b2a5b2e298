"""The vehicle (paper IV-A-3): the kinematic Eq. (dynamics) or the MuJoCo quadrotor, batched over worlds.

Every vehicle has ``reset(positions (W,3), seeds=None)``, ``step(u_cmd (W,3), wind (W,3), dt=cfg.dt)
-> positions (W,3)``, ``position``/``velocity`` (W,3), ``attitude`` (W,4) quaternions (w, x, y, z),
``host_data(world=0)`` (a mujoco.MjData showing the current pose) and ``sync(data_list)``.
"""
from __future__ import annotations

from typing import Union

from ..config import ConfigError, VehicleConfig
from .kinematic import KinematicVehicle
from .quadrotor import CascadedController, DroneModel, QuadrotorVehicle, drag_force

__all__ = ["make_vehicle", "Vehicle", "KinematicVehicle", "QuadrotorVehicle", "MjWarpQuadrotor",
           "CascadedController", "DroneModel", "drag_force"]


def __getattr__(name):
    if name == "MjWarpQuadrotor":       # imported on demand: mujoco_warp is heavy to import
        from .mjwarp_backend import MjWarpQuadrotor
        return MjWarpQuadrotor
    raise AttributeError(name)


Vehicle = Union[KinematicVehicle, QuadrotorVehicle, "MjWarpQuadrotor"]


def make_vehicle(cfg: VehicleConfig, nworld: int = 1, model=None) -> Vehicle:
    """The vehicle of `cfg.kind` (and `cfg.backend` for the quadrotor) for `nworld` worlds.

    `model` is a compiled mujoco.MjModel of a scene holding models/quadrotor.xml: required for the
    quadrotor, optional for the kinematic vehicle (which then mirrors its pose into `datas`).
    """
    if isinstance(nworld, bool) or int(nworld) != nworld or nworld < 1:
        raise ConfigError(f"nworld = {nworld!r} must be an integer >= 1")
    nworld = int(nworld)
    if cfg.kind == "kinematic":
        return KinematicVehicle(cfg, nworld, model)
    if cfg.backend == "mujoco":
        return QuadrotorVehicle(cfg, nworld, model)
    from .mjwarp_backend import MjWarpQuadrotor
    return MjWarpQuadrotor(cfg, nworld, model)
