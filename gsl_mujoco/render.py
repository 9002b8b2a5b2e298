"""Offscreen frames of the flying world with the plume drawn in, and videos (EGL; Mesa on a CPU).

A frame is the MuJoCo scene (floor, obstacles, drone, true-source and estimated-source markers) plus
geoms added to the renderer's scene after update_scene (mjv_initGeom into scene.geoms):
  - the plume: a subsample of the active puffs as translucent ellipsoids of semi-axes sigma, coloured
    (viridis) and faded by their peak concentration m / ((2 pi)^{3/2} sx sy sz), log-scaled;
  - the flown path: capsules between consecutive positions;
  - on the top camera, a halo on the drone (it is 0.45 m wide in a 256 m view).
Shadows and reflections are off (frames are about ten times cheaper).
"""
from __future__ import annotations

import os

os.environ.setdefault("MUJOCO_GL", "egl")  # no display on servers: offscreen through EGL

import mujoco
import numpy as np

__all__ = ["render_frame", "record_episode", "write_video", "release_renderers", "puff_colours",
           "CAMERAS"]

CAMERAS = ("chase", "top", "overview", "drone_cam")
MAX_PUFFS = 400                   # puffs drawn per frame (ours: a subsample keeps frames cheap)
PUFF_ALPHA = (0.06, 0.35)         # alpha of the faintest / densest puff (ours)
PATH_SEGMENTS = 300               # capsules of the flown path at most (ours)
PATH_WIDTH = 0.08                 # capsule radius of the path [m] (ours)
PATH_WIDTH_TOP = 0.6              # ... on the top camera, ~0.5 px at 640 px over 256 m (ours)
PATH_RGBA = (1.0, 0.55, 0.0, 0.9)
HALO_RADIUS = 2.5                 # drone halo on the top camera [m] (ours)
_EXTRA_GEOMS = MAX_PUFFS + PATH_SEGMENTS + 8
_IDENTITY = np.eye(3).ravel()


def _resolve(source):
    """(physics, task or None) from a dm_env, a gymnasium env (wrapped or not) or a Physics."""
    inner = getattr(source, "unwrapped", source)
    inner = getattr(inner, "dm_env", inner)
    if hasattr(inner, "physics") and hasattr(inner, "task"):
        return inner.physics, inner.task
    if hasattr(inner, "model") and hasattr(inner, "data"):
        return inner, None
    raise TypeError(f"cannot render {type(source).__name__}: pass a gsl dm_env, a GSLEnv or a Physics")


def _renderer(physics, width: int, height: int) -> mujoco.Renderer:
    cache = physics.__dict__.setdefault("_gsl_renderers", {})
    key = (int(width), int(height))
    if key not in cache:
        model = physics.model.ptr
        if width > model.vis.global_.offwidth or height > model.vis.global_.offheight:
            raise ValueError(f"frame {width}x{height} exceeds the offscreen buffer "
                             f"{model.vis.global_.offwidth}x{model.vis.global_.offheight} of models/scene.xml")
        r = mujoco.Renderer(model, height=int(height), width=int(width), max_geom=model.ngeom + _EXTRA_GEOMS + 100)
        r.scene.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = False
        r.scene.flags[mujoco.mjtRndFlag.mjRND_REFLECTION] = False
        cache[key] = r
    return cache[key]


def release_renderers(physics) -> None:
    """Free the GL contexts of the renderers made for `physics`."""
    for r in physics.__dict__.pop("_gsl_renderers", {}).values():
        r.close()


def puff_colours(peak, c_lo: float, c_hi: float) -> np.ndarray:
    """RGBA (N, 4) of puffs with peak concentrations (N,) [kg/m^3]: viridis of log10(peak) on
    [log10 c_lo, log10 c_hi], alpha rising from PUFF_ALPHA[0] to PUFF_ALPHA[1]."""
    from matplotlib import colormaps

    t = (np.log10(np.maximum(peak, 1e-30)) - np.log10(c_lo)) / (np.log10(c_hi) - np.log10(c_lo))
    t = np.clip(t, 0.0, 1.0)
    rgba = colormaps["viridis"](t)
    rgba[:, 3] = PUFF_ALPHA[0] + (PUFF_ALPHA[1] - PUFF_ALPHA[0]) * t
    return rgba


def _add_geom(scene, gtype, size, pos, rgba) -> bool:
    if scene.ngeom >= scene.maxgeom:
        return False
    mujoco.mjv_initGeom(scene.geoms[scene.ngeom], gtype, np.asarray(size, np.float64),
                        np.asarray(pos, np.float64), _IDENTITY, np.asarray(rgba, np.float32))
    scene.ngeom += 1
    return True


def _add_puffs(scene, task, max_puffs: int) -> int:
    """Draw a subsample of the active puffs; returns how many were drawn."""
    snap = task.plume.puff_snapshot(0)
    n = len(snap["mass"])
    if n == 0:
        return 0
    pick = np.unique(np.linspace(0, n - 1, min(n, max_puffs)).round().astype(int))
    sigma = snap["sigma"][pick]
    peak = snap["mass"][pick] / ((2.0 * np.pi) ** 1.5 * np.prod(sigma, axis=1))
    # Colour scale: from a tenth of the sensor's noise floor to twice its saturation ceiling.
    rgba = puff_colours(peak, task.sensor_cfg.noise_std / 10.0, 2.0 * task.sensor_cfg.c_ceil)
    drawn = 0
    for p, s, c in zip(snap["pos"][pick], sigma, rgba):
        drawn += _add_geom(scene, mujoco.mjtGeom.mjGEOM_ELLIPSOID, s, p, c)
    return drawn


def _add_path(scene, path, width: float) -> None:
    pts = np.asarray(path, np.float64)
    if len(pts) < 2:
        return
    idx = np.unique(np.linspace(0, len(pts) - 1, min(len(pts), PATH_SEGMENTS + 1)).round().astype(int))
    pts = pts[idx]
    for a, b in zip(pts[:-1], pts[1:]):
        if scene.ngeom >= scene.maxgeom:
            return
        if np.linalg.norm(b - a) < 1e-6:
            continue
        g = scene.geoms[scene.ngeom]
        mujoco.mjv_initGeom(g, mujoco.mjtGeom.mjGEOM_CAPSULE, np.zeros(3), np.zeros(3), _IDENTITY,
                            np.asarray(PATH_RGBA, np.float32))
        mujoco.mjv_connector(g, mujoco.mjtGeom.mjGEOM_CAPSULE, width, a, b)
        scene.ngeom += 1


def render_frame(env_or_physics, camera: str = "chase", width: int = 320, height: int = 240,
                 plume: bool = True, path: bool = True, max_puffs: int = MAX_PUFFS) -> np.ndarray:
    """One RGB frame, uint8 (height, width, 3). With a task (dm_env or GSLEnv) the plume and the
    flown path are drawn in; a bare Physics shows the scene only."""
    physics, task = _resolve(env_or_physics)
    model = physics.model.ptr
    if mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, camera) < 0:
        known = [model.camera(i).name for i in range(model.ncam)]
        raise ValueError(f"camera = {camera!r} is not a camera of the scene; cameras: {known}")
    r = _renderer(physics, width, height)
    r.update_scene(physics.data.ptr, camera=camera)
    if task is not None:
        if plume:
            _add_puffs(r.scene, task, max_puffs)
        if path:
            _add_path(r.scene, task.context.path, PATH_WIDTH_TOP if camera == "top" else PATH_WIDTH)
    if camera == "top":
        _add_geom(r.scene, mujoco.mjtGeom.mjGEOM_SPHERE, (HALO_RADIUS, 0, 0), physics.drone_position()
                  if hasattr(physics, "drone_position") else physics.named.data.qpos["drone_root"][:3],
                  (1.0, 1.0, 1.0, 0.6))
    return r.render().copy()


def record_episode(env, policy, steps: int, camera: str = "chase", width: int = 320, height: int = 240,
                   seed: int | None = None, every: int = 1, progress: bool = False) -> list:
    """Frames of one episode of a GSLEnv flown by `policy(obs) -> action` for at most `steps` control
    steps (fewer if it ends): a frame after the reset and after every `every`-th step."""
    obs, _ = env.reset(seed=seed)
    frames = [render_frame(env, camera, width, height)]
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=steps, unit="step", desc="render")
    try:
        for k in range(1, steps + 1):
            obs, _, terminated, truncated, _ = env.step(policy(obs))
            if k % every == 0 or terminated or truncated:
                frames.append(render_frame(env, camera, width, height))
            if bar is not None:
                bar.update(1)
            if terminated or truncated:
                break
    finally:
        if bar is not None:
            bar.close()
    return frames


def write_video(frames, path, fps: float = 10.0) -> None:
    """Write frames (uint8 (H, W, 3)) as an H.264 mp4 with imageio-ffmpeg (its bundled ffmpeg)."""
    import imageio.v2 as imageio

    if len(frames) == 0:
        raise ValueError("no frames to write")
    os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
    with imageio.get_writer(str(path), format="FFMPEG", fps=fps, codec="libx264", quality=6,
                            pixelformat="yuv420p", macro_block_size=8) as writer:
        for f in frames:
            writer.append_data(np.asarray(f, np.uint8))
