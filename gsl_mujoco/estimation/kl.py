"""KL-divergence model-mismatch detector, Eqs. (softmax_kl, kl_mismatch) (paper III-A-3)."""
from __future__ import annotations

import numpy as np

from ..config.estimation import KLConfig
from .forward import ForwardModel

__all__ = ["min_max", "kl_mismatch", "window_mismatch"]


def _mask(x: np.ndarray, mask) -> np.ndarray:
    m = np.ones(x.shape, bool) if mask is None else np.asarray(mask, dtype=bool)
    if m.shape != x.shape:
        raise ValueError(f"mask {m.shape} must match the buffers {x.shape}")
    return m


def min_max(x, mask=None) -> np.ndarray:
    """(x - min) / (max - min) per world over the masked entries of x (W,Nb); constant rows -> 0.
    Masked-out entries are returned as 0."""
    x = np.asarray(x, dtype=float)
    if x.ndim != 2:
        raise ValueError(f"x {x.shape} must be (W, Nb)")
    m = _mask(x, mask)
    lo = np.min(x, axis=1, keepdims=True, where=m, initial=np.inf)
    hi = np.max(x, axis=1, keepdims=True, where=m, initial=-np.inf)
    span = hi - lo
    good = np.isfinite(span) & (span > 0)
    out = (x - np.where(good, lo, 0.0)) / np.where(good, span, 1.0)
    return np.where(m & good, out, 0.0)


def _log_softmax(c: np.ndarray, tau: float, m: np.ndarray) -> np.ndarray:
    z = np.where(m, c / tau, -np.inf)
    top = np.max(z, axis=1, keepdims=True)
    top = np.where(np.isfinite(top), top, 0.0)
    z -= top
    with np.errstate(divide="ignore", invalid="ignore"):           # empty rows give NaN, masked later
        return z - np.log(np.sum(_exp_where(z, m), axis=1, keepdims=True))


def _exp_where(z: np.ndarray, m: np.ndarray) -> np.ndarray:
    """exp(z) where m, 0 elsewhere: the numbers of np.where(m, np.exp(z), 0) for z = -inf outside m,
    without the exponentials of the masked-out entries (the slow path of numpy's exp at -inf)."""
    return np.exp(z, out=np.zeros_like(z), where=m)


def kl_mismatch(obs, pred, tau: float, mask=None) -> np.ndarray:
    """D_KL(q || p) (W,) of Eq. (kl_mismatch), q = softmax(min_max(obs) / tau), p likewise from pred
    (Eq. (softmax_kl)), over the masked entries of the buffers obs, pred (W,Nb). 0 for an empty row."""
    obs, pred = np.asarray(obs, dtype=float), np.asarray(pred, dtype=float)
    if obs.shape != pred.shape or obs.ndim != 2:
        raise ValueError(f"obs {obs.shape} and pred {pred.shape} must both be (W, Nb)")
    if not tau > 0:
        raise ValueError(f"tau = {tau!r} must be > 0")
    m = _mask(obs, mask)
    log_q = _log_softmax(min_max(obs, m), tau, m)
    log_p = _log_softmax(min_max(pred, m), tau, m)
    with np.errstate(invalid="ignore"):
        terms = np.where(m, _exp_where(log_q, m) * (log_q - log_p), 0.0)
    return np.maximum(terms.sum(axis=1), 0.0)                          # >= 0 up to round-off


def window_mismatch(samples: dict, theta, forward: ForwardModel, cfg: KLConfig) -> np.ndarray:
    """D_KL over the samples of MLE.newest(worlds, cfg.buffer) ('y', 'r', 'wind', 'mask'), predicted
    at theta (W,3) with each sample's filtered wind -> (W,)."""
    theta = np.asarray(theta, dtype=float)
    pred = forward.predict(samples["r"], samples["wind"], theta[:, None, :])[:, 0, :]
    return kl_mismatch(samples["y"], pred, cfg.tau, samples["mask"])
