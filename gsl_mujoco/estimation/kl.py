"""KL-divergence model-mismatch detector, Eqs. (softmax_kl, kl_mismatch) (paper III-A-3).

The arithmetic is torch's, in float64, on the device its inputs live on: with the forward model's
"warp" backend on a GPU the window's samples (MLE.newest_on_device) and predictions stay on the card
and only the scores (W,) come back; elsewhere the host's numpy buffers are viewed as CPU tensors without a copy.
"""
from __future__ import annotations

import numpy as np
import torch

from ..config.estimation import KLConfig
from ..warp_util import upload
from .forward import ForwardModel

__all__ = ["min_max", "kl_mismatch", "window_mismatch"]


def _tensor(x) -> torch.Tensor:
    """x as a float64 tensor (a view of a float64 numpy array)."""
    return torch.as_tensor(np.asarray(x, dtype=float) if not torch.is_tensor(x) else x, dtype=torch.float64)


def _mask(x: torch.Tensor, mask) -> torch.Tensor:
    if mask is None:
        return torch.ones(x.shape, dtype=torch.bool, device=x.device)
    m = torch.as_tensor(np.asarray(mask, dtype=bool) if not torch.is_tensor(mask) else mask, device=x.device)
    if m.shape != x.shape:
        raise ValueError(f"mask {tuple(m.shape)} must match the buffers {tuple(x.shape)}")
    return m.to(torch.bool)


def _min_max(x: torch.Tensor, m: torch.Tensor) -> torch.Tensor:
    """(x - min) / (max - min) per row over the entries where m; constant or empty rows and the
    entries outside m -> 0."""
    lo = torch.where(m, x, torch.inf).amin(dim=1, keepdim=True)
    hi = torch.where(m, x, -torch.inf).amax(dim=1, keepdim=True)
    span = hi - lo
    good = torch.isfinite(span) & (span > 0)
    out = (x - torch.where(good, lo, 0.0)) / torch.where(good, span, 1.0)
    return torch.where(m & good, out, 0.0)


def _log_softmax(c: torch.Tensor, tau: float, m: torch.Tensor) -> torch.Tensor:
    """log softmax(c / tau) over the entries where m (Eq. softmax_kl); empty rows give NaN (masked later)."""
    z = torch.where(m, c / tau, -torch.inf)
    top = z.amax(dim=1, keepdim=True)
    z = z - torch.where(torch.isfinite(top), top, 0.0)
    return z - torch.log(torch.where(m, torch.exp(z), 0.0).sum(dim=1, keepdim=True))


def _kl(obs: torch.Tensor, pred: torch.Tensor, tau: float, m: torch.Tensor) -> torch.Tensor:
    log_q = _log_softmax(_min_max(obs, m), tau, m)
    log_p = _log_softmax(_min_max(pred, m), tau, m)
    terms = torch.where(m, torch.exp(log_q) * (log_q - log_p), 0.0)
    return terms.sum(dim=1).clamp_min(0.0)                              # >= 0 up to round-off


def min_max(x, mask=None) -> np.ndarray:
    """(x - min) / (max - min) per world over the masked entries of x (W,Nb); constant rows -> 0.
    Masked-out entries are returned as 0."""
    x = _tensor(x)
    if x.dim() != 2:
        raise ValueError(f"x {tuple(x.shape)} must be (W, Nb)")
    return _min_max(x, _mask(x, mask)).numpy()


def kl_mismatch(obs, pred, tau: float, mask=None) -> np.ndarray:
    """D_KL(q || p) (W,) of Eq. (kl_mismatch), q = softmax(min_max(obs) / tau), p likewise from pred
    (Eq. (softmax_kl)), over the masked entries of the buffers obs, pred (W,Nb). 0 for an empty row."""
    obs, pred = _tensor(obs), _tensor(pred)
    if obs.shape != pred.shape or obs.dim() != 2:
        raise ValueError(f"obs {tuple(obs.shape)} and pred {tuple(pred.shape)} must both be (W, Nb)")
    if not tau > 0:
        raise ValueError(f"tau = {tau!r} must be > 0")
    return _kl(obs, pred, float(tau), _mask(obs, mask)).numpy()


def window_mismatch(samples: dict, theta, forward: ForwardModel, cfg: KLConfig) -> np.ndarray:
    """D_KL over the samples of MLE.newest(worlds, cfg.buffer) ('y', 'r', 'wind', 'mask'), predicted
    at theta (W,3) with each sample's filtered wind -> (W,). With the forward model's "warp" backend
    the samples are on its device (MLE.newest_on_device) or go there in two uploads (the forward
    kernel's float32 inputs by ForwardModel.predict_uploaded, y and the mask in float64); the scores
    come back in one copy."""
    theta = np.asarray(theta, dtype=float)
    if forward.cfg.backend != "warp":
        pred = forward.predict(samples["r"], samples["wind"], theta[:, None, :])[:, 0, :]
        return kl_mismatch(samples["y"], pred, cfg.tau, samples["mask"])
    if torch.is_tensor(samples["y"]):
        th = upload(theta[:, None, :], samples["y"].device)
        pred = forward.predict_on_device(samples["r"], samples["wind"], th)[:, 0, :]
        return _kl(samples["y"], pred, float(cfg.tau), samples["mask"]).cpu().numpy()
    pred = forward.predict_uploaded(samples["r"], samples["wind"], theta[:, None, :])[:, 0, :]
    k = pred.shape[1]
    y_and_mask = upload(np.concatenate([np.asarray(samples["y"], dtype=float),
                                        np.asarray(samples["mask"], dtype=bool)], axis=1), forward.device)
    return _kl(y_and_mask[:, :k], pred, float(cfg.tau), y_and_mask[:, k:] > 0.5).cpu().numpy()
