"""Rewards of Sec. IV-F, batched over worlds: every input has a leading world axis W, every output is (W,).

    posterior shift   Delta W1 = sum_d W1(P_k^(d), P_{k-1}^(d))         (marginal 1-Wasserstein, Eq. r_emd)
    information       R^W1   = [mu_w [Delta W1 - delta_j]^+]_0^R_max                       Eq. (r_emd)
    progress          R^prog = [mu_p (|r_{k-1} - theta| - |r_k - theta|)]_-1^1            Eq. (r_prog)
    safety            R^safe = -lambda_s |u_S|
    step              R_k    = [R^W1 + R^prog + xi + R^safe]_-R_cl^R_cl                   Eq. (r_step)
    terminal          R_+ (success), -R_o (timeout), -R_c (collision)

theta in R^prog is privileged (the true source): it shapes the reward only and never enters the state.
"""
from __future__ import annotations

import numpy as np

from .config import RewardConfig
from .w1_native import merged_w1_sum, sorted_w1_sum

__all__ = ["wasserstein1_weighted", "wasserstein1_same_support", "posterior_shift", "r_emd", "r_prog",
           "r_safe", "r_step", "terminal_reward", "step_reward"]


def _normalised(w: np.ndarray, name: str) -> np.ndarray:
    if np.any(w < 0) or not np.all(np.isfinite(w)):
        raise ValueError(f"{name} must be finite and >= 0")
    total = w.sum(axis=1, keepdims=True)
    if np.any(total <= 0):
        raise ValueError(f"{name} must have a positive sum in every world (got sums {total.ravel()})")
    return w / total


def wasserstein1_weighted(x_a, w_a, x_b, w_b) -> np.ndarray:
    """Exact 1-D W1 between weighted empirical distributions: x_a, w_a (W, N); x_b, w_b (W, M) -> (W,).

    W1 = integral |F_a(z) - F_b(z)| dz. On the merged sorted support z_0 <= ... <= z_L the CDF
    difference is constant between neighbours, so W1 = sum_i |F_a(z_i) - F_b(z_i)| (z_{i+1} - z_i).
    Weights need not be normalised (each row is normalised to sum 1).
    """
    x_a, w_a, x_b, w_b = (np.asarray(v, dtype=np.float64) for v in (x_a, w_a, x_b, w_b))
    for name, x, w in (("a", x_a, w_a), ("b", x_b, w_b)):
        if x.ndim != 2 or x.shape != w.shape:
            raise ValueError(f"x_{name} {x.shape} and w_{name} {w.shape} must have the same shape (W, N)")
    if x_a.shape[0] != x_b.shape[0]:
        raise ValueError(f"x_a has {x_a.shape[0]} worlds, x_b has {x_b.shape[0]}")
    signed = np.concatenate([_normalised(w_a, "w_a"), -_normalised(w_b, "w_b")], axis=1)
    return merged_w1_sum(x_a[:, :, None], _stable_sort(x_a)[:, :, None], x_b[:, :, None],
                         _stable_sort(x_b)[:, :, None], signed)


def _stable_sort(x: np.ndarray) -> np.ndarray:
    return np.argsort(x, axis=1, kind="stable")


def wasserstein1_same_support(x, w_a, w_b, order=None) -> np.ndarray:
    """wasserstein1_weighted(x, w_a, x, w_b) for two weightings of the same points x (W, N): one sort
    of N points instead of 2N (the PF between resamplings moves only its weights), none if the caller
    holds the sort: order (W, N) = np.argsort(x, axis=1, kind="stable")."""
    x = np.asarray(x, dtype=np.float64)
    w_a, w_b = (np.asarray(w, dtype=np.float64) for w in (w_a, w_b))
    if x.ndim != 2 or w_a.shape != x.shape or w_b.shape != x.shape:
        raise ValueError(f"x {x.shape}, w_a {w_a.shape} and w_b {w_b.shape} must have the same shape (W, N)")
    if order is None:
        order = _stable_sort(x)
    elif np.shape(order) != x.shape:
        raise ValueError(f"order {np.shape(order)} must have the shape of x {x.shape}")
    signed = _normalised(w_a, "w_a") - _normalised(w_b, "w_b")
    return sorted_w1_sum(x[:, :, None], np.asarray(order)[:, :, None], signed)


def posterior_shift(particles_prev, weights_prev, particles, weights, order=None, order_prev=None,
                    worlds=None, moved=None) -> np.ndarray:
    """Delta W1 of Eq. (r_emd): the sum over the 3 coordinates of the marginal W1 shift [m] -> (n,)
    for the worlds (n,) (all W if None; the arrays are not copied for them).

    particles_prev (W, N, 3), weights_prev (W, N); particles (W, M, 3), weights (W, M), all finite.
    Worlds whose particles did not move (no resampling this step) take the same-support form. order
    (W, M, 3) and order_prev (W, N, 3), optional, are the stable argsorts of `particles` and
    `particles_prev` along axis 1 (ParticleFilter.axis_order now and before the update): with them
    no world sorts. moved (n,) bool, optional, says which of the worlds' particles changed (the PF's
    `resampled`); without it they are compared point by point. Where it is False, particles_prev and
    order_prev are not read (ParticleFilter.before keeps them only for the resampled worlds).
    """
    p0, p1 = np.asarray(particles_prev, dtype=np.float64), np.asarray(particles, dtype=np.float64)
    if p0.ndim != 3 or p1.ndim != 3 or p0.shape[2] != 3 or p1.shape[2] != 3 or p0.shape[0] != p1.shape[0]:
        raise ValueError(f"particles must be (W, N, 3) with the same W; got {p0.shape} and {p1.shape}")
    w0, w1 = np.asarray(weights_prev, dtype=np.float64), np.asarray(weights, dtype=np.float64)
    if w0.shape != p0.shape[:2] or w1.shape != p1.shape[:2]:
        raise ValueError(f"weights {w0.shape}, {w1.shape} must be (W, N) for particles {p0.shape}, {p1.shape}")
    for name, o, p in (("order", order, p1), ("order_prev", order_prev, p0)):
        if o is not None and np.shape(o) != p.shape:
            raise ValueError(f"{name} {np.shape(o)} must have the shape of its particles {p.shape}")
    order = _stable_sort(p1) if order is None else order
    rows = np.arange(p1.shape[0]) if worlds is None else np.asarray(worlds, dtype=np.int64).reshape(-1)
    out = np.zeros(rows.size)
    if moved is not None:
        same = ~np.asarray(moved, dtype=bool).reshape(-1)
        if same.shape != rows.shape:
            raise ValueError(f"moved has {same.size} entries, expected one per world ({rows.size})")
    elif p0.shape == p1.shape:
        same = np.all(p0[rows] == p1[rows], axis=(1, 2))
    else:
        same = np.zeros(rows.size, bool)
    # the weights are normalised once for the 3 coordinates
    if same.any():
        kept = rows[same]
        out[same] = sorted_w1_sum(p1, order, _normalised(w1[kept], "w_a") - _normalised(w0[kept], "w_b"), kept)
    if not same.all():
        moved = rows[~same]
        signed = np.concatenate([_normalised(w1[moved], "w_a"), -_normalised(w0[moved], "w_b")], axis=1)
        out[~same] = merged_w1_sum(p1, order, p0, _stable_sort(p0) if order_prev is None else order_prev,
                                   signed, moved)
    return out


def r_emd(delta_w1, cfg: RewardConfig) -> np.ndarray:
    """Eq. (r_emd): [mu_w [Delta W1 - delta_j]^+] clipped to [0, R_max]."""
    excess = np.maximum(np.asarray(delta_w1, dtype=np.float64) - cfg.delta_j, 0.0)
    return np.clip(cfg.mu_w * excess, 0.0, cfg.R_max)


def r_prog(r_prev, r, theta, cfg: RewardConfig) -> np.ndarray:
    """Eq. (r_prog): [mu_p (|r_{k-1} - theta| - |r_k - theta|)] clipped to [-1, 1]; r, theta (W, 3)."""
    r_prev, r, theta = (np.asarray(v, dtype=np.float64) for v in (r_prev, r, theta))
    gain = np.linalg.norm(r_prev - theta, axis=-1) - np.linalg.norm(r - theta, axis=-1)
    return np.clip(cfg.mu_p * gain, -1.0, 1.0)


def r_safe(u_safety, cfg: RewardConfig) -> np.ndarray:
    """Safety penalty -lambda_s |u_S| for the barrier correction u_S (W, 3) [m/s] (Sec. IV-F)."""
    return -cfg.lambda_s * np.linalg.norm(np.asarray(u_safety, dtype=np.float64), axis=-1)


def r_step(w1, prog, safe, cfg: RewardConfig) -> np.ndarray:
    """Eq. (r_step): [R^W1 + R^prog + xi + R^safe] clipped to [-R_cl, R_cl]."""
    return np.clip(np.asarray(w1) + np.asarray(prog) + cfg.xi + np.asarray(safe), -cfg.R_cl, cfg.R_cl)


def terminal_reward(success, timeout, collision, cfg: RewardConfig) -> np.ndarray:
    """R^term in {R_+, -R_o, -R_c}, 0 while running; flags (W,) bool.

    When several flags are set in one step: a collision wins (a crash is never a success), then a
    success (reaching the source on the last step counts), then the timeout.
    """
    success, timeout, collision = (np.asarray(v, dtype=bool) for v in (success, timeout, collision))
    return np.where(collision, -cfg.R_c, np.where(success, cfg.R_plus, np.where(timeout, -cfg.R_o, 0.0)))


def step_reward(cfg: RewardConfig, delta_w1, r_prev, r, theta, u_safety, success, timeout, collision):
    """Total reward R_k + R^term (W,) and its terms {'w1','prog','time','safety','terminal'} (each (W,)).

    delta_w1 (W,) from posterior_shift (0 where no filter runs yet); r_prev, r, theta, u_safety (W, 3);
    success, timeout, collision (W,) bool. The four step terms are logged unclipped; their sum is
    clipped by Eq. (r_step) before the terminal reward is added.
    """
    nworld = np.shape(delta_w1)[0]
    for name, v in (("r_prev", r_prev), ("r", r), ("theta", theta), ("u_safety", u_safety)):
        if np.shape(v) != (nworld, 3):
            raise ValueError(f"{name} has shape {np.shape(v)}, expected ({nworld}, 3)")
    for name, v in (("success", success), ("timeout", timeout), ("collision", collision)):
        if np.shape(v) != (nworld,):
            raise ValueError(f"{name} has shape {np.shape(v)}, expected ({nworld},)")
    w1 = r_emd(delta_w1, cfg)
    prog = r_prog(r_prev, r, theta, cfg)
    safe = r_safe(u_safety, cfg)
    term = terminal_reward(success, timeout, collision, cfg)
    terms = {"w1": w1, "prog": prog, "time": np.full_like(w1, cfg.xi), "safety": safe, "terminal": term}
    return r_step(w1, prog, safe, cfg) + term, terms
