"""The 15-D RL state s_k of Eq. (state) (Sec. IV-A-1), batched over worlds.

Order: r_tilde (3), u_tilde^w (3), c_tilde, c^det, v_tilde^emgr (3), D_tilde, H_tilde, n_tilde, zeta_tilde^{-1}.
The concentration features c_tilde and c^det come from ``gsl_mujoco.sensing`` (compress, detected).
"""
from __future__ import annotations

import numpy as np

from .config import StateConfig
from .config._validate import check_array

__all__ = ["STATE_NAMES", "STATE_LOW", "STATE_HIGH", "STATE_DIM", "emgr_hint", "zeta_feature", "build_state"]

STATE_NAMES = ("r_x", "r_y", "r_z", "u_x", "u_y", "u_z", "c", "c_det",
               "v_emgr_x", "v_emgr_y", "v_emgr_z", "d_kl", "entropy", "n_void", "zeta_inv")
STATE_DIM = len(STATE_NAMES)
STATE_LOW = np.array([0.0] * 8 + [-1.0] * 3 + [0.0] * 4, dtype=np.float32)
STATE_HIGH = np.ones(STATE_DIM, dtype=np.float32)


def emgr_hint(v_emgr, d_kl, cfg: StateConfig = StateConfig()) -> np.ndarray:
    """v_tilde^emgr = v_emgr / v_max * exp(-[D_KL - delta_h]^+), Eq. (emgr_hint); (W, 3), (W,) -> (W, 3),
    clipped to [-1, 1]."""
    v = np.asarray(v_emgr, dtype=float)
    gain = np.exp(-np.maximum(np.asarray(d_kl, dtype=float) - cfg.delta_h, 0.0))
    return np.clip(v / cfg.v_max * gain[:, None], -1.0, 1.0)


def zeta_feature(inv_trace, cfg: StateConfig = StateConfig()) -> np.ndarray:
    """zeta_tilde^{-1} = (1 + zeta^{-1} / zeta_sc)^{-1} (Eq. (state)), zeta^{-1} = 1 / (tr W + eps_W)."""
    return 1.0 / (1.0 + np.asarray(inv_trace, dtype=float) / cfg.zeta_sc)


def build_state(r, wind, c_tilde, c_det, v_emgr, d_kl, entropy, n_void, inv_trace, *, n_particles: int,
                cfg: StateConfig = StateConfig(), domain=(256.0, 128.0, 128.0)) -> np.ndarray:
    """s_k (W, 15) float32 of Eq. (state).

    r, wind, v_emgr: (W, 3) [m], [m/s], [m/s]; c_tilde: log-compressed signal (W,) in [0, 1];
    c_det: detection flag (W,); d_kl: D_KL (W,) [nat]; entropy: PF entropy H (W,) [nat];
    n_void: steps since the last detection (W,); inv_trace: zeta^{-1} (W,).
    H_max = ln n_particles (the entropy of uniform weights).
    """
    r = np.asarray(r, dtype=float)
    if r.ndim != 2 or r.shape[1] != 3:
        raise ValueError(f"r has shape {r.shape}, expected (W, 3)")
    n = r.shape[0]
    if int(n_particles) < 2:
        raise ValueError(f"n_particles = {n_particles!r} must be >= 2 (H_max = ln n_particles)")
    vec, sca = (n, 3), (n,)
    r = check_array("r", r, vec)
    wind = check_array("wind", wind, vec)
    d_kl = check_array("d_kl", d_kl, sca)
    s = np.empty((n, STATE_DIM), dtype=np.float64)
    s[:, 0:3] = np.clip(r / np.asarray(domain, dtype=float), 0.0, 1.0)
    s[:, 3:6] = np.clip(wind / cfg.u_max_w, -1.0, 1.0) * 0.5 + 0.5
    s[:, 6] = np.clip(check_array("c_tilde", c_tilde, sca), 0.0, 1.0)
    s[:, 7] = (check_array("c_det", c_det, sca) > 0).astype(float)
    s[:, 8:11] = emgr_hint(check_array("v_emgr", v_emgr, vec), d_kl, cfg)
    s[:, 11] = np.clip(d_kl / cfg.d_max, 0.0, 1.0)
    s[:, 12] = np.clip(check_array("entropy", entropy, sca) / np.log(int(n_particles)), 0.0, 1.0)
    s[:, 13] = np.clip(check_array("n_void", n_void, sca) / cfg.n_max, 0.0, 1.0)
    inv_trace = check_array("inv_trace", inv_trace, sca)
    if np.any(inv_trace < 0):
        raise ValueError(f"inv_trace holds negative values (min {inv_trace.min()!r}); 1 / (tr W + eps_W) > 0")
    s[:, 14] = zeta_feature(inv_trace, cfg)
    return s.astype(np.float32)
