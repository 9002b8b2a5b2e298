"""Warp start-up and device names shared by every Warp module."""
from __future__ import annotations

import warp as wp

from .config import ConfigError

_initialised = False


def init_warp() -> None:
    """Initialise Warp once, quietly: no start-up banner or per-module load lines on stdout (they
    would corrupt JSON printed by the benchmarks); warnings still reach stderr."""
    global _initialised
    if not _initialised:
        wp.config.log_level = wp.LOG_WARNING
        wp.init()
        _initialised = True


def resolve_device(device: str) -> str:
    """Validate a device name ('cpu', 'cuda' or 'cuda:N') and return Warp's name for it."""
    init_warp()
    if device == "cpu":
        return "cpu"
    if device.startswith("cuda"):
        if not wp.is_cuda_available():
            raise ConfigError(f"device = {device!r} but no CUDA device is available; use 'cpu'")
        return "cuda:0" if device == "cuda" else device
    raise ConfigError(f"device = {device!r} is not one of ['cpu', 'cuda', 'cuda:N']")


def device_sync(device: str):
    """A function that waits for the kernels queued on `device`'s main streams, Warp's and torch's
    (for timing), or None on the CPU, whose Warp kernels finish before their launch returns. A plume
    step in flight on its own stream (PlumeWorld.step_async) is not waited for: the block that
    finishes it pays what of it the host did not hide."""
    name = resolve_device(device)
    if name == "cpu":
        return None
    import torch

    torch_stream = torch.cuda.current_stream(torch.device(name))

    def wait():
        wp.synchronize_stream(wp.get_stream(name))
        torch_stream.synchronize()

    return wait
