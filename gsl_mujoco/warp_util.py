"""Warp start-up and device names shared by every Warp module."""
from __future__ import annotations

import warp as wp

from .config import ConfigError

_initialised = False


def init_warp() -> None:
    """Initialise Warp once, quietly (no per-module compile chatter on stdout)."""
    global _initialised
    if not _initialised:
        wp.config.quiet = True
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
