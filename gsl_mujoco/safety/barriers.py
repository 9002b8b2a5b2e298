"""Barrier functions h_i(r) of the safety filter and their gradients, batched over worlds (Sec. IV-E).

Barrier order along the axis M: the K obstacle slots, then the floor z - z_min and the ceiling
z_max - z of the flight band, then (with ``cfg.lateral_walls``) the walls x, L_x - x, y, L_y - y.
Every h is a signed distance in metres (> 0 on the safe side) and every valid gradient is a unit
vector. All of them are convex in r (sphere exteriors, half-spaces), so
h(r + s) >= h(r) + grad h(r)^T s for any step s: what makes the discrete-time guarantee exact.
"""
from __future__ import annotations

import numpy as np

from ..config import ConfigError, RCBFConfig
from ..config._validate import check_array

__all__ = ["barriers", "barrier_values", "margins", "num_barriers", "check_inputs", "check_shapes",
           "check_obstacle_values"]

_TINY = 1e-12   # |r - c| below this has no direction; the gradient falls back to +z (ours)


def num_barriers(num_obstacles: int, cfg: RCBFConfig) -> int:
    """M = K obstacles + floor + ceiling (+ 4 lateral walls)."""
    return num_obstacles + 2 + (4 if cfg.lateral_walls else 0)


def margins(num_obstacles: int, cfg: RCBFConfig) -> np.ndarray:
    """(M,) margins subtracted from h to give h_eff: delta_s for obstacles, band_margin for the rest."""
    m = np.full(num_barriers(num_obstacles, cfg), cfg.band_margin)
    m[:num_obstacles] = cfg.delta_s
    return m


def check_inputs(r, obstacles, counts, nworld: int | None = None, max_obstacles: int | None = None):
    """Validated float64 r (W,3), obstacles (W,K,4) and int counts (W,); messages name the field."""
    r, obstacles, counts = check_shapes(r, obstacles, counts, nworld, max_obstacles)
    check_obstacle_values(obstacles, counts)
    return r, obstacles, counts


def check_shapes(r, obstacles, counts, nworld: int | None = None, max_obstacles: int | None = None):
    """check_inputs without the checks of the slots' values (check_obstacle_values): shapes, finite r,
    integer counts in [0, K]."""
    r = check_array("r", r, (nworld, 3))
    w = r.shape[0]
    obstacles = check_array("obstacles", obstacles, (w, None, 4), finite=False)
    k = obstacles.shape[1]
    if max_obstacles is not None and k > max_obstacles:
        raise ConfigError(f"obstacles has {k} slots per world, more than max_obstacles = {max_obstacles}")
    counts_in = np.asarray(counts)
    integral = counts_in.dtype.kind in "iu" or (
        counts_in.dtype.kind == "f" and np.all(np.isfinite(counts_in)) and np.all(counts_in % 1 == 0))
    if not integral:
        raise ConfigError(f"counts = {counts_in!r} must hold integers")
    counts = check_array("counts", counts_in, (w,), dtype=np.int64)
    if np.any((counts < 0) | (counts > k)):
        raise ConfigError(f"counts = {counts.tolist()} must lie in [0, {k}] (the obstacle slots)")
    return r, obstacles, counts


def check_obstacle_values(obstacles: np.ndarray, counts: np.ndarray) -> None:
    """The slots below counts (in [0, K]) finite with radius > 0; else a ConfigError."""
    k = obstacles.shape[1]
    used = np.arange(k)[None, :] < counts[:, None]
    if not np.all(np.isfinite(obstacles[used])):
        raise ConfigError("obstacles holds non-finite values in a slot below counts")
    if np.any(obstacles[used][:, 3] <= 0.0):
        raise ConfigError("obstacles radius (column 3) must be > 0 in every slot below counts")


def barriers(r, obstacles, counts, cfg: RCBFConfig):
    """Raw barriers h (W,M) [m], gradients grad (W,M,3) and the valid mask (W,M).

    Obstacle i: h = |r - c_i| - R_i, grad = (r - c_i)/|r - c_i|; floor h = z - z_min, grad = +z;
    ceiling h = z_max - z, grad = -z; walls likewise. Slots at or beyond counts are invalid
    (h = +inf, grad = 0). The margins of h_eff = h - delta are not applied here (see ``margins``).
    """
    return barrier_values(*check_inputs(r, obstacles, counts), cfg)


def barrier_values(r: np.ndarray, obstacles: np.ndarray, counts: np.ndarray, cfg: RCBFConfig):
    """``barriers`` on inputs already validated by ``check_inputs`` (the filter's hot path)."""
    w, k = obstacles.shape[:2]
    m = num_barriers(k, cfg)
    h = np.full((w, m), np.inf)
    grad = np.zeros((w, m, 3))
    valid = np.zeros((w, m), dtype=bool)

    used = np.arange(k)[None, :] < counts[:, None]
    diff = r[:, None, :] - np.where(used[..., None], obstacles[..., :3], 0.0)
    dist = np.linalg.norm(diff, axis=-1)
    safe = np.maximum(dist, _TINY)[..., None]
    g_obs = np.where(dist[..., None] > _TINY, diff / safe, np.array([0.0, 0.0, 1.0]))
    h[:, :k] = np.where(used, dist - np.where(used, obstacles[..., 3], 0.0), np.inf)
    grad[:, :k] = np.where(used[..., None], g_obs, 0.0)
    valid[:, :k] = used

    planes = [(2, +1.0, cfg.z_min), (2, -1.0, cfg.z_max)]
    if cfg.lateral_walls:
        lx, ly = cfg.domain_xy
        planes += [(0, +1.0, 0.0), (0, -1.0, lx), (1, +1.0, 0.0), (1, -1.0, ly)]
    for j, (axis, sign, bound) in enumerate(planes, start=k):
        h[:, j] = sign * (r[:, axis] - bound)
        grad[:, j, axis] = sign
        valid[:, j] = True
    return h, grad, valid
