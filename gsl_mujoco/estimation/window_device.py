"""The MLE's sliding window of samples (y, r, filtered wind) mirrored on the forward model's device.

With ForwardConfig.backend "warp" the MLE's search (mle_device.py) and the KL detector (kl.py) read
window samples on the device. Each control step sends only the new samples there (MLE.add), so that
a search or a KL check gathers its worlds' samples on the device instead of gathering them on the host
and uploading them (at 8 192 worlds ~0.5 k searching and ~2.5 k checked worlds a step, ~10 MB).

The ring has the slots of the host's (MLE._y, _r, _u: slot k % N holds a world's k-th sample since
its reset), in float64: the values read here are the host's, bit for bit.
"""
from __future__ import annotations

import numpy as np
import torch
import warp as wp

from ..warp_launch import launch
from ..warp_util import resolve_device, torch_stream, upload

__all__ = ["DeviceWindow"]


@wp.kernel
def _write(samples: wp.array2d(dtype=wp.float64), ring: wp.array3d(dtype=wp.float64)):
    """ring[row, slot] = (y, r, u) of each sample (row, slot, y, r, u)."""
    i = wp.tid()
    row, slot = int(samples[i, 0]), int(samples[i, 1])
    for k in range(7):
        ring[row, slot, k] = samples[i, 2 + k]


@wp.kernel
def _newest(ring: wp.array3d(dtype=wp.float64), rows: wp.array(dtype=wp.int64), count: wp.array(dtype=wp.int64),
            samples: wp.array3d(dtype=wp.float64), mask: wp.array2d(dtype=wp.bool)):
    """samples[i, j] = the j-th of the newest samples.shape[1] samples of world rows[i], which holds
    count[i] since its reset (oldest first, left-aligned; mask False past the filled ones)."""
    i, j = wp.tid()
    size, n = wp.int64(ring.shape[1]), wp.int64(samples.shape[1])
    filled = wp.min(count[i], size)
    col = wp.max(filled - n, wp.int64(0)) + wp.int64(j)
    slot = int((count[i] - filled + wp.min(col, size - wp.int64(1))) % size)
    for q in range(7):
        samples[i, j, q] = ring[int(rows[i]), slot, q]
    mask[i, j] = col < filled


class DeviceWindow:
    """(W, N, 7) samples (y, r_x, r_y, r_z, u_x, u_y, u_z) on `device` (a torch device)."""

    def __init__(self, nworld: int, window: int, device):
        self.device = torch.device(device)
        self._warp_device = resolve_device(str(self.device))
        self.window = int(window)
        self._ring = torch.zeros((int(nworld), self.window, 7), dtype=torch.float64, device=self.device)
        self._cols = torch.arange(self.window, device=self.device)                # search_window's mask

    def reset(self, worlds: np.ndarray) -> None:
        """Zero the worlds' samples, as MLE.reset zeroes the host's."""
        self._ring[upload(np.asarray(worlds, dtype=np.int64), self.device)] = 0.0

    def write(self, rows: np.ndarray, slots: np.ndarray, y: np.ndarray, r: np.ndarray, u: np.ndarray):
        """Store sample (y[i], r[i], u[i]) in slot slots[i] of world rows[i] (distinct worlds), in one
        upload and one launch; -> the uploaded samples (n, 9) float64 (row, slot, y, r, u) as a device
        tensor, for the forward model's predict_into."""
        packed = np.concatenate([np.asarray(rows, dtype=float)[:, None], np.asarray(slots, dtype=float)[:, None],
                                 np.asarray(y, dtype=float)[:, None], r, u], axis=1)
        samples = upload(packed, self.device)
        launch(_write, len(packed), [samples, self._ring], self._warp_device, stream=torch_stream(self._warp_device))
        return samples

    def search_window(self, rows: np.ndarray, filled: np.ndarray) -> torch.Tensor:
        """The window of ForwardModel.upload_window for the worlds rows (n,) with filled (n,) samples:
        (n, N, 8) float32 (y centred over the filled slots as mle.centred, the 0/1 mask, r, u), slots in
        ring order as MLE._search uploads them."""
        n = len(rows)
        index = upload(np.concatenate([rows, filled]).astype(np.int64), self.device)
        samples = self._ring[index[:n]]
        mask = (self._cols[None, :] < index[n:, None]).to(torch.float64)
        y = samples[:, :, 0]
        mean = (y * mask).sum(dim=1, keepdim=True) / mask.sum(dim=1, keepdim=True).clamp(min=1.0)
        return torch.cat([((y - mean) * mask)[:, :, None], mask[:, :, None], samples[:, :, 1:]],
                         dim=2).to(torch.float32)

    def newest(self, rows: np.ndarray, count: np.ndarray, n: int) -> dict:
        """MLE.newest on the device: the newest n (<= N) samples of the worlds rows (k,), which hold
        count (k,) samples since their reset, as device tensors 'y' (k,n), 'r' and 'wind' (k,n,3) and
        'mask' (k,n) bool (views of one gather, a launch); the very values MLE.newest gathers on the
        host."""
        k, n = len(rows), min(int(n), self.window)
        index = upload(np.concatenate([rows, count]).astype(np.int64), self.device)
        samples = torch.empty((k, n, 7), dtype=torch.float64, device=self.device)
        mask = torch.empty((k, n), dtype=torch.bool, device=self.device)
        launch(_newest, (k, n), [self._ring, index[:k], index[k:], samples, mask], self._warp_device,
               stream=torch_stream(self._warp_device))
        return {"y": samples[:, :, 0], "r": samples[:, :, 1:4], "wind": samples[:, :, 4:7], "mask": mask}
