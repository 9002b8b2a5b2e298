"""The flying world's scene: seeded episode sampling and the MuJoCo model with obstacles placed.

Episode rules (paper V-A, shared/reference/constants.md):
  - source theta: x, y uniform in the stage's centred region, z uniform in [0, 12] m (sim);
  - obstacles: 3 to 5 spheres (paper), radius 5-12 m (sim), inside the domain, the source outside
    every sphere by `source_clearance`;
  - drone spawn r_0: more than 30 m horizontally from the source and more than 5 m from every sphere
    surface (sim), at an altitude in the flight band. Unlike the authors' simulator, whose Stage 2/3
    spawn test never passes (the drone always starts at one point), every rule here is satisfiable
    and the spawn is drawn anew each episode.
Sampling is by rejection with `TaskConfig.max_tries` attempts per item and an error naming the rule.
"""
from __future__ import annotations

import math

import mujoco
import numpy as np

from .config import ConfigError, PlumeConfig, TaskConfig
from .models import path as model_path

__all__ = ["SCENE_XML", "build_spec", "build_model", "obstacle_geom_ids", "place_obstacles",
           "place_marker", "sample_episode", "HIDDEN_Z"]

SCENE_XML = "scene.xml"
HIDDEN_Z = -100.0        # where unused obstacle slots and the unset estimate sit [m] (below the floor)
_TOP_CAMERA_FOVY = 45.0  # vertical field of view of the "top" camera [deg] (models/scene.xml)
_CHASE_OFFSET = (-5.0, -2.0, 2.2)  # chase camera offset from the drone's centre of mass [m] (ours)


def _look_quat(offset) -> np.ndarray:
    """Quaternion of a camera at `offset` from a target, looking at it with the world z up in the image."""
    z = np.asarray(offset, dtype=float)
    z /= np.linalg.norm(z)                        # the camera looks along -z
    x = np.cross((0.0, 0.0, 1.0), z)
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    quat = np.zeros(4)
    mujoco.mju_mat2Quat(quat, np.column_stack([x, y, z]).ravel())
    return quat


def build_spec(plume_cfg: PlumeConfig | None = None) -> mujoco.MjSpec:
    """models/scene.xml fitted to the domain: floor, top camera, obstacle slots, chase camera."""
    cfg = plume_cfg or PlumeConfig()
    lx, ly, lz = (float(v) for v in cfg.domain)
    spec = mujoco.MjSpec.from_file(str(model_path(SCENE_XML)))
    floor = spec.geom("floor")
    floor.pos = [lx / 2, ly / 2, 0.0]
    floor.size = [lx / 2, ly / 2, 1.0]
    land = spec.geom("land")
    land.pos = [lx / 2, ly / 2, -0.5]
    land.size = [3 * lx, 3 * ly, 1.0]
    spec.material("ground").texrepeat = [lx / 8.0, ly / 8.0]      # 8 m squares
    spec.stat.center = [lx / 2, ly / 2, 20.0]
    spec.stat.extent = float(max(lx, ly, lz)) * 0.6
    # Height at which the top camera's view spans the domain in a 4:3 frame, with 5 % slack.
    half = math.tan(math.radians(_TOP_CAMERA_FOVY) / 2)
    spec.camera("top").pos = [lx / 2, ly / 2, 1.05 * max(lx * 0.75, ly) / (2 * half)]
    n_slots = sum(1 for g in spec.geoms if g.name.startswith("obstacle"))
    template = spec.geom("obstacle0")
    for i in range(n_slots, cfg.max_obstacles):
        spec.worldbody.add_geom(name=f"obstacle{i}", type=mujoco.mjtGeom.mjGEOM_SPHERE, size=[1.0, 0, 0],
                                pos=[0.0, 0.0, HIDDEN_Z], material="obstacle", rgba=template.rgba,
                                contype=0, conaffinity=0)
    spec.body("drone").add_camera(name="chase", mode=mujoco.mjtCamLight.mjCAMLIGHT_TRACKCOM,
                                  pos=list(_CHASE_OFFSET), quat=_look_quat(_CHASE_OFFSET), fovy=50.0)
    return spec


def build_model(plume_cfg: PlumeConfig | None = None, timestep: float | None = None) -> mujoco.MjModel:
    """The compiled scene; `timestep` [s] sets model.opt.timestep (the quadrotor's physics step)."""
    spec = build_spec(plume_cfg)
    if timestep is not None:
        spec.option.timestep = float(timestep)
    return spec.compile()


def obstacle_geom_ids(model: mujoco.MjModel) -> np.ndarray:
    """Geom ids of the obstacle slots obstacle0, obstacle1, ... in order."""
    ids = []
    while True:
        gid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, f"obstacle{len(ids)}")
        if gid < 0:
            return np.asarray(ids, dtype=int)
        ids.append(gid)


def place_obstacles(model: mujoco.MjModel, obstacles) -> None:
    """Move the first K slots onto the spheres (K, 4) rows (cx, cy, cz, r); hide the rest.

    Takes effect at the next mj_forward / mj_kinematics (world geoms are placed by mj_kinematics).
    """
    obs = np.asarray(obstacles, dtype=float).reshape(-1, 4)
    ids = obstacle_geom_ids(model)
    if len(obs) > len(ids):
        raise ConfigError(f"obstacles has {len(obs)} rows but the scene has {len(ids)} obstacle slots "
                          f"(PlumeConfig.max_obstacles)")
    for i, gid in enumerate(ids):
        if i < len(obs):
            model.geom_pos[gid] = obs[i, :3]
            model.geom_size[gid, 0] = obs[i, 3]
            model.geom_rbound[gid] = obs[i, 3]
            model.geom_rgba[gid, 3] = 1.0
        else:
            model.geom_pos[gid] = (0.0, 0.0, HIDDEN_Z)
            model.geom_size[gid, 0] = 1.0
            model.geom_rbound[gid] = 1.0
            model.geom_rgba[gid, 3] = 0.0


def place_marker(model: mujoco.MjModel, name: str, position) -> None:
    """Put the marker geom `name` ("source" or "estimate") at `position` (3,), or hide it when None."""
    gid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, name)
    if gid < 0:
        raise ValueError(f"marker {name!r} is not a geom of the scene; markers: ['source', 'estimate']")
    if position is None:
        model.geom_pos[gid] = (0.0, 0.0, HIDDEN_Z)
        model.geom_rgba[gid, 3] = 0.0
    else:
        model.geom_pos[gid] = np.asarray(position, dtype=float).reshape(3)
        model.geom_rgba[gid, 3] = 1.0


def _rejection(draw, accept, what: str, rule: str, tries: int):
    for _ in range(tries):
        x = draw()
        if accept(x):
            return x
    raise RuntimeError(f"could not sample the {what} in {tries} tries (rule: {rule}); relax the "
                       f"TaskConfig (e.g. fewer or smaller obstacles, smaller distances) or raise max_tries")


def sample_episode(rng: np.random.Generator, stage_cfg: TaskConfig, plume_cfg: PlumeConfig) -> dict:
    """One episode's layout: dict(source (3,), obstacles (K, 4), spawn (3,)) drawn from `rng`."""
    stage_cfg.check_domain(plume_cfg)
    lx, ly, _ = (float(v) for v in plume_cfg.domain)
    rx, ry = stage_cfg.source_region
    z0, z1 = stage_cfg.source_height
    source = np.array([rng.uniform((lx - rx) / 2, (lx + rx) / 2), rng.uniform((ly - ry) / 2, (ly + ry) / 2),
                       rng.uniform(z0, z1)])

    k = int(rng.integers(stage_cfg.obstacle_count[0], stage_cfg.obstacle_count[1] + 1))
    r_lo, r_hi = stage_cfg.obstacle_radius
    h_lo, h_hi = stage_cfg.obstacle_height
    clearance = stage_cfg.source_clearance

    def draw_obstacle():
        r = rng.uniform(r_lo, r_hi)
        return np.array([rng.uniform(r, lx - r), rng.uniform(r, ly - r), rng.uniform(h_lo, h_hi), r])

    obstacles = np.empty((k, 4))
    for i in range(k):
        obstacles[i] = _rejection(
            draw_obstacle, lambda o: np.linalg.norm(o[:3] - source) > o[3] + clearance,
            f"obstacle {i}", f"the source lies more than {clearance} m outside every sphere",
            stage_cfg.max_tries)

    return {"source": source, "obstacles": obstacles, "spawn": sample_spawn(rng, source, obstacles, stage_cfg, plume_cfg)}


def sample_spawn(rng: np.random.Generator, source, obstacles, stage_cfg: TaskConfig,
                 plume_cfg: PlumeConfig) -> np.ndarray:
    """A drone spawn (3,) for a given source and obstacles (K,4): more than spawn_source_distance
    horizontally from the source and more than spawn_obstacle_clearance from every sphere (sim)."""
    lx, ly, _ = (float(v) for v in plume_cfg.domain)
    source = np.asarray(source, dtype=float)
    obstacles = np.asarray(obstacles, dtype=float).reshape(-1, 4)
    m = stage_cfg.spawn_margin
    s0, s1 = stage_cfg.spawn_height
    d_src, d_obs = stage_cfg.spawn_source_distance, stage_cfg.spawn_obstacle_clearance

    def spawn_ok(p):
        if np.hypot(*(p[:2] - source[:2])) <= d_src:
            return False
        return bool(np.all(np.linalg.norm(obstacles[:, :3] - p, axis=1) - obstacles[:, 3] > d_obs))

    return _rejection(
        lambda: np.array([rng.uniform(m, lx - m), rng.uniform(m, ly - m), rng.uniform(s0, s1)]), spawn_ok,
        "drone spawn", f"more than {d_src} m horizontally from the source and more than {d_obs} m from "
        f"every obstacle surface", stage_cfg.max_tries)

