"""Grünwald-Letnikov fractional filter of the measured wind, Eq. (gl_weights) (paper III-A-1)."""
from __future__ import annotations

import numpy as np
import torch
import warp as wp

from ..config import ConfigError
from ..config._validate import check_int, check_range
from ..warp_launch import launch
from ..warp_util import resolve_device, torch_stream, upload

__all__ = ["gl_weights", "FractionalWindFilter", "DeviceFractionalWindFilter"]


def _check_alpha(alpha) -> float:
    check_range("alpha", alpha, -0.9, 0.0)
    return float(alpha)


def gl_weights(alpha: float, n: int) -> np.ndarray:
    """Eq. (gl_weights): w_0 = 1, w_j = w_{j-1} (1 - (alpha + 1) / j), then l1-normalised -> (n,).

    alpha in [-0.9, 0]; alpha = 0 is the identity (a delta), alpha < 0 a fractional integral whose
    weights decay like j^-(1 + alpha) (long memory).
    """
    alpha = _check_alpha(alpha)
    check_int("n", n, 1)
    j = np.arange(1, n, dtype=float)
    w = np.concatenate(([1.0], np.cumprod(1.0 - (alpha + 1.0) / j)))
    return w / np.abs(w).sum()


class FractionalWindFilter:
    """u~_k = (w_bar * u)_k over the last `length` samples of each world; w_0 weighs the newest.

    Until `length` samples exist the available ones are used with the first weights renormalised,
    so the filter of a constant wind is that constant from the first sample on. Every update appends
    one sample to every world, so all worlds share the ring's write position; a reset world's older
    slots are zero, which the renormalised weights never reach.
    """

    def __init__(self, alpha: float, length: int, nworld: int = 1):
        self.alpha = _check_alpha(alpha)
        check_int("length", length, 1)
        check_int("nworld", nworld, 1)
        self.length, self.nworld = int(length), int(nworld)
        self._raw = np.abs(gl_weights(self.alpha, self.length))
        # row n - 1: the weights of a world with n samples (the first n, renormalised), n = 1 .. length
        table = np.where(np.arange(self.length)[None, :] <= np.arange(self.length)[:, None], self._raw[None, :], 0.0)
        self._table = table / table.sum(axis=1, keepdims=True)
        self._hist = np.zeros((self.nworld, self.length, 3))   # ring buffer, slot k % length
        self._count = np.zeros(self.nworld, dtype=np.int64)    # samples seen since reset
        self._slot = 0                                         # where the next sample goes
        self.filtered = np.zeros((self.nworld, 3))

    def reset(self, worlds=None) -> None:
        """Forget the history of the given worlds (all if None)."""
        idx = slice(None) if worlds is None else np.asarray(worlds)
        self._hist[idx] = 0.0
        self._count[idx] = 0
        self.filtered[idx] = 0.0

    def _winds(self, wind) -> np.ndarray:
        """wind as float (W,3), else a ConfigError naming its shape."""
        u = np.asarray(wind, dtype=float)
        if u.shape != (self.nworld, 3):
            raise ConfigError(f"wind has shape {u.shape}; expected ({self.nworld}, 3)")
        return u

    def _advance(self) -> tuple:
        """Count the new sample: (its slot, samples per world (W,))."""
        slot = self._slot
        self._slot = (slot + 1) % self.length
        self._count += 1
        return slot, np.minimum(self._count, self.length)

    def update(self, wind) -> np.ndarray:
        """Append wind (W,3) [m/s] to every world's history -> filtered wind (W,3)."""
        u = self._winds(wind)
        slot, n = self._advance()
        self._hist[:, slot] = u
        newest_first = (slot - np.arange(self.length)) % self.length
        self.filtered = np.einsum("wj,wjc->wc", self._table[n - 1], self._hist[:, newest_first])
        return self.filtered.copy()


@wp.kernel
def _device_update(packed: wp.array2d(dtype=wp.float64), slot: int, table: wp.array2d(dtype=wp.float64),
                   hist: wp.array2d(dtype=wp.vec3d), filtered: wp.array(dtype=wp.vec3d)):
    """World w appends its wind packed[w, :3] at the ring's slot and filters its packed[w, 3] samples,
    newest first (FractionalWindFilter.update)."""
    w = wp.tid()
    length = hist.shape[1]
    hist[w, slot] = wp.vec3d(packed[w, 0], packed[w, 1], packed[w, 2])
    weights = int(packed[w, 3]) - 1
    total = wp.vec3d()
    for lag in range(length):
        total += table[weights, lag] * hist[w, (slot - lag + length) % length]
    filtered[w] = total


class DeviceFractionalWindFilter(FractionalWindFilter):
    """FractionalWindFilter with the wind histories on a torch device (the forward model's, with its
    "warp" backend): each update hands over the new winds (W,3) and the sample counts in one upload,
    appends and filters in one kernel and takes back the filtered winds; the same sums, up to float64
    round-off of their order."""

    def __init__(self, alpha: float, length: int, nworld: int = 1, device: str = "cpu"):
        super().__init__(alpha, length, nworld)
        self.device = torch.device(device)
        self._warp_device = resolve_device(str(self.device))
        self._hist = torch.zeros((self.nworld, self.length, 3), dtype=torch.float64, device=self.device)
        self._table_t = torch.as_tensor(self._table, device=self.device)

    def update(self, wind) -> np.ndarray:
        """FractionalWindFilter.update on the device."""
        u = self._winds(wind)
        slot, n = self._advance()
        packed = upload(np.concatenate([u, n[:, None]], axis=1), self.device)                   # (W,4)
        out = torch.empty((self.nworld, 3), dtype=torch.float64, device=self.device)
        launch(_device_update, self.nworld, [packed, slot, self._table_t, self._hist, out], self._warp_device,
               stream=torch_stream(self._warp_device))
        self.filtered = out.cpu().numpy()
        return self.filtered.copy()
