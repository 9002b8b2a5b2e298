"""The onboard gas sensor, Eq. (observation_model), and the concentration features of Eq. (state).

Readings are puffs only (Eq. (puff_conc_final)) plus the ambient bias b and Gaussian noise: no
Eulerian scalar is added on top (a defect of the authors' simulator).
"""
from __future__ import annotations

import numpy as np

from .config import ConfigError, SensorConfig
from .philox import Streams, world_sequences


class Sensor:
    """y = C + b + eps, eps ~ N(0, sigma_e^2), for nworld drones (Eq. (observation_model)).

    seed: nworld ints (one stream per world, default_rng(seed_i): a world of a batched mission draws
    the noise it draws alone) or one int (one stream per world spawned from it), so each world's
    noise is reproducible and independent of the others. With a `device` (the GPU rollouts'
    forward.backend "warp") the streams are Philox streams drawn there in one call for all worlds
    (gsl_mujoco.philox), the same seeds' other numbers.
    """

    def __init__(self, cfg: SensorConfig, nworld: int = 1, seed=0, device: str | None = None):
        if int(nworld) < 1:
            raise ConfigError(f"nworld = {nworld!r} must be >= 1")
        self.cfg = cfg
        self.nworld = int(nworld)
        self.device = device
        self.reset(seed)

    def reset(self, seed) -> None:
        """Restart the noise streams (int, or one int per world)."""
        seeds = np.asarray(seed).reshape(-1)
        if seeds.dtype.kind not in "iu":
            raise ConfigError(f"seed = {seed!r} must be an int or {self.nworld} ints")
        if self.device is not None:
            self._streams = Streams(seeds, self.nworld, self.device)
        else:
            self._rngs = [np.random.default_rng(q) for q in world_sequences(seeds, self.nworld)]

    def measure(self, true_conc, worlds=None) -> np.ndarray:
        """Readings y (n, ...) [kg/m^3] from true concentrations C (n, ...) of the worlds `worlds`
        (index array (n,); None: all nworld), drawn from those worlds' streams only."""
        c = np.asarray(true_conc, np.float64)
        rows = None if worlds is None else np.asarray(worlds, dtype=np.int64).reshape(-1)
        n = self.nworld if rows is None else rows.size
        if c.ndim == 0 or c.shape[0] != n:
            raise ConfigError(f"true_conc has shape {c.shape}, expected ({n}, ...)")
        if self.device is not None:
            m = int(np.prod(c.shape[1:], dtype=np.int64))
            noise = self._streams.normal(rows, m).cpu().numpy().reshape(c.shape)
        else:
            rngs = self._rngs if rows is None else [self._rngs[i] for i in rows]
            noise = np.stack([rng.standard_normal(c.shape[1:]) for rng in rngs])
        return c + self.cfg.bias + self.cfg.noise_std * noise


def signal(y, cfg: SensorConfig) -> np.ndarray:
    """Bias-corrected signal c^sig = [y - b]^+ (Eq. (state))."""
    return np.maximum(np.asarray(y, np.float64) - cfg.bias, 0.0)


def detected(sig, cfg: SensorConfig) -> np.ndarray:
    """Plume detection flag c^det = 1[c^sig > 3 sigma_e] (Eq. (state)), as bool."""
    return np.asarray(sig, np.float64) > cfg.detection_threshold


def compress(sig, cfg: SensorConfig) -> np.ndarray:
    """Log-compressed concentration [ln(1 + c^sig/kappa_c) / ln(1 + c_ceil/kappa_c)]_0^1 (Eq. (state))."""
    s = np.maximum(np.asarray(sig, np.float64), 0.0)
    return np.clip(np.log1p(s / cfg.kappa_c) / np.log1p(cfg.c_ceil / cfg.kappa_c), 0.0, 1.0)
