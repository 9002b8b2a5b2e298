"""A spatially uniform, steady wind with the attributes of ``WindField`` (docs/ARCHITECTURE.md).

For tests and analytic checks of the puffs: the Gaussian plume solution holds exactly in a constant
wind, which the stable-fluids solver of wind.py does not produce.
"""
from __future__ import annotations

import math

import numpy as np
import warp as wp

from ..config import ConfigError, PlumeConfig
from ..warp_util import resolve_device


class UniformWind:
    """u(x, t) = U (cos phi, sin phi, 0) everywhere, with WindField's attributes and methods."""

    def __init__(self, cfg: PlumeConfig, nworld: int = 1, device: str = "cpu"):
        self.cfg = cfg
        self.nworld = int(nworld)
        self.device = resolve_device(device)
        self.h = wp.vec3(*cfg.cell_size)
        nx, ny, nz = cfg.grid
        self.velocity = wp.zeros((self.nworld, nx, ny, nz), dtype=wp.vec3, device=self.device)
        self.obstacles = wp.zeros((self.nworld, max(cfg.max_obstacles, 1)), dtype=wp.vec4, device=self.device)
        self.obstacle_counts = wp.zeros(self.nworld, dtype=wp.int32, device=self.device)
        self._mean = np.zeros((self.nworld, 3))

    def reset(self, seeds, obstacles, counts, mean_speed=None, direction=None) -> None:
        """Constant wind per world: mean_speed [m/s] (None: cfg.mean_wind_speed) along direction [rad]
        (None: cfg.wind_direction_deg, or 0 when that is None). Obstacles only block puffs here."""
        n = self.nworld
        speed = np.full(n, self.cfg.mean_wind_speed) if mean_speed is None else np.asarray(mean_speed, float)
        if direction is None:
            deg = self.cfg.wind_direction_deg or 0.0
            direction = np.full(n, math.radians(deg))
        direction = np.asarray(direction, float)
        obs = np.asarray(obstacles, float).reshape(n, -1, 4)
        counts = np.asarray(counts, np.int32).reshape(n)
        if obs.shape[1] > self.obstacles.shape[1] or (counts > obs.shape[1]).any():
            raise ConfigError(f"obstacles: {obs.shape[1]} slots / counts {counts.tolist()} exceed "
                              f"max_obstacles = {self.cfg.max_obstacles}")
        self._mean = np.stack([speed * np.cos(direction), speed * np.sin(direction), np.zeros(n)], 1)
        field = np.broadcast_to(self._mean[:, None, None, None, :], (n, *self.cfg.grid, 3))
        self.velocity.assign(np.ascontiguousarray(field, dtype=np.float32))
        slots = np.zeros((n, self.obstacles.shape[1], 4), np.float32)
        slots[:, :obs.shape[1]] = obs
        self.obstacles.assign(slots)
        self.obstacle_counts.assign(counts)

    def step(self, dt: float) -> None:
        """A steady wind does not change."""

    def mean_wind(self) -> np.ndarray:
        return self._mean.copy()
