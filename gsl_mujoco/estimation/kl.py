"""KL-divergence model-mismatch detector, Eqs. (softmax_kl, kl_mismatch) (paper III-A-3).

The arithmetic is one Warp kernel, a thread per world's buffer of N_b samples, in float64, on the
device its inputs live on: with the forward model's "warp" backend on a GPU the window's samples
(MLE.newest_on_device) and predictions stay on the card and only the scores (W,) come back (one launch
where torch's operations took ~50 a check); host arrays go to a CPU launch.
"""
from __future__ import annotations

import numpy as np
import torch
import warp as wp

from ..config.estimation import KLConfig
from ..warp_launch import launch
from ..warp_util import init_warp, torch_stream, upload
from .forward import ForwardModel

__all__ = ["min_max", "kl_mismatch", "window_mismatch"]

init_warp()
wp.set_module_options({"enable_backward": False})


@wp.func
def row_range(x: wp.array2d(dtype=wp.float64), m: wp.array2d(dtype=wp.bool), w: int) -> wp.vec2d:
    """(min, max - min) of row w over the entries where m; (0, 0) for a constant, empty or non-finite
    row, whose entries then all scale to 0."""
    lo = wp.float64(wp.inf)
    hi = wp.float64(-wp.inf)
    bad = bool(False)
    for j in range(x.shape[1]):
        if m[w, j]:
            bad = bad or wp.isnan(x[w, j])
            lo = wp.min(lo, x[w, j])
            hi = wp.max(hi, x[w, j])
    span = hi - lo
    if bad or not wp.isfinite(span) or span <= wp.float64(0.0):
        return wp.vec2d(wp.float64(0.0), wp.float64(0.0))
    return wp.vec2d(lo, span)


@wp.func
def scaled(x: wp.float64, r: wp.vec2d) -> wp.float64:
    """(x - min) / (max - min) with the row's range r (0 where the row has none)."""
    if r[1] == wp.float64(0.0):
        return wp.float64(0.0)
    return (x - r[0]) / r[1]


@wp.func
def log_normaliser(x: wp.array2d(dtype=wp.float64), m: wp.array2d(dtype=wp.bool), w: int, r: wp.vec2d,
                   tau: wp.float64) -> wp.vec2d:
    """(top, log sum exp(z - top)) of z = scaled(x) / tau over the entries where m: log softmax(z)_j =
    z_j - top - log sum (Eq. softmax_kl)."""
    top = wp.float64(-wp.inf)
    for j in range(x.shape[1]):
        if m[w, j]:
            top = wp.max(top, scaled(x[w, j], r) / tau)
    total = wp.float64(0.0)
    for j in range(x.shape[1]):
        if m[w, j]:
            total += wp.exp(scaled(x[w, j], r) / tau - top)
    return wp.vec2d(top, wp.log(total))


@wp.kernel
def mismatch_rows(obs: wp.array2d(dtype=wp.float64), pred: wp.array2d(dtype=wp.float64),
                  m: wp.array2d(dtype=wp.bool), tau: wp.float64, out: wp.array(dtype=wp.float64)):
    """out[w] = D_KL(q || p) of Eq. (kl_mismatch) over the entries of row w where m, q and p the softmax
    of the min-max scaled obs and pred at temperature tau (0 for an empty row, >= 0 up to round-off)."""
    w = wp.tid()
    rq, rp = row_range(obs, m, w), row_range(pred, m, w)
    nq, np_ = log_normaliser(obs, m, w, rq, tau), log_normaliser(pred, m, w, rp, tau)
    total = wp.float64(0.0)
    for j in range(obs.shape[1]):
        if m[w, j]:
            log_q = scaled(obs[w, j], rq) / tau - nq[0] - nq[1]
            log_p = scaled(pred[w, j], rp) / tau - np_[0] - np_[1]
            total += wp.exp(log_q) * (log_q - log_p)
    out[w] = wp.max(total, wp.float64(0.0))


@wp.kernel
def min_max_rows(x: wp.array2d(dtype=wp.float64), m: wp.array2d(dtype=wp.bool), out: wp.array2d(dtype=wp.float64)):
    """out = (x - min) / (max - min) per row over the entries where m, 0 elsewhere and on rows without
    a range."""
    w = wp.tid()
    r = row_range(x, m, w)
    for j in range(x.shape[1]):
        out[w, j] = wp.float64(0.0)
        if m[w, j]:
            out[w, j] = scaled(x[w, j], r)


def _rows(x, name: str, shape=None) -> torch.Tensor:
    """x (W,Nb) as a float64 tensor: a device tensor as it is (or converted), host values viewed."""
    x = x.to(torch.float64) if torch.is_tensor(x) else torch.from_numpy(np.array(x, dtype=float))
    if x.dim() != 2 or (shape is not None and x.shape != shape):
        raise ValueError(f"{name} {tuple(x.shape)} must be (W, Nb)" + (f" like the buffers {tuple(shape)}" if shape else ""))
    return x


def _mask(mask, x: torch.Tensor) -> torch.Tensor:
    if mask is None:
        return torch.ones(x.shape, dtype=torch.bool, device=x.device)
    m = mask.to(torch.bool) if torch.is_tensor(mask) else torch.from_numpy(np.array(mask, dtype=bool))
    if m.shape != x.shape:
        raise ValueError(f"mask {tuple(m.shape)} must match the buffers {tuple(x.shape)}")
    return m.to(x.device)


def _launch(kernel, out: torch.Tensor, *args) -> np.ndarray:
    """kernel over the rows of args[0] on its device -> out on the host; on a GPU in order with the
    work on torch's current stream."""
    device = wp.device_from_torch(out.device)
    launch(kernel, out.shape[0], [*args, out], device, stream=torch_stream(device.alias))
    return out.cpu().numpy()


def min_max(x, mask=None) -> np.ndarray:
    """(x - min) / (max - min) per world over the masked entries of x (W,Nb); constant rows -> 0.
    Masked-out entries are returned as 0."""
    x = _rows(x, "x")
    return _launch(min_max_rows, torch.empty_like(x), x, _mask(mask, x))


def kl_mismatch(obs, pred, tau: float, mask=None) -> np.ndarray:
    """D_KL(q || p) (W,) of Eq. (kl_mismatch), q = softmax(min_max(obs) / tau), p likewise from pred
    (Eq. (softmax_kl)), over the masked entries of the buffers obs, pred (W,Nb). 0 for an empty row."""
    obs = _rows(obs, "obs")
    pred = _rows(pred, "pred", obs.shape)
    if not tau > 0:
        raise ValueError(f"tau = {tau!r} must be > 0")
    out = torch.empty(obs.shape[0], dtype=torch.float64, device=obs.device)
    return _launch(mismatch_rows, out, obs, pred, _mask(mask, obs), wp.float64(tau))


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
        return kl_mismatch(samples["y"], pred, cfg.tau, samples["mask"])
    pred = forward.predict_uploaded(samples["r"], samples["wind"], theta[:, None, :])[:, 0, :]
    k = pred.shape[1]
    y_and_mask = upload(np.concatenate([np.asarray(samples["y"], dtype=float),
                                        np.asarray(samples["mask"], dtype=bool)], axis=1), forward.device)
    return kl_mismatch(y_and_mask[:, :k], pred, cfg.tau, y_and_mask[:, k:] > 0.5)
