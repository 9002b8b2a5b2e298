"""Warp start-up, device names and the CUDA streams shared by every Warp module."""
from __future__ import annotations

import contextlib

import warp as wp

from .config import ConfigError

_initialised = False


def init_warp() -> None:
    """Initialise Warp once, quietly: no start-up banner or per-module load lines on stdout (they
    would corrupt JSON printed by the benchmarks); warnings still reach stderr."""
    global _initialised
    if not _initialised:
        wp.config.log_level = wp.LOG_WARNING
        wp.config.enable_cpu_blocks = True      # the SOR's block of threads per world runs on the CPU too
        wp.init()
        _initialised = True


def block_lanes(device, lanes: int) -> int:
    """The block_dim of a kernel that shares a row's work between `lanes` threads on a card: `lanes`
    there, 1 on the CPU, whose emulated lanes would only add work (one lane does the row in order)."""
    return 1 if wp.get_device(device).is_cpu else int(lanes)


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
    """A function that waits for the kernels queued on `device`'s current streams, Warp's and torch's
    (for timing), or None on the CPU, whose Warp kernels finish before their launch returns. A plume
    step in flight on its own stream (PlumeWorld.step_async) is not waited for: the block that
    finishes it pays what of it the host did not hide."""
    name = resolve_device(device)
    if name == "cpu":
        return None
    import torch

    def wait():
        wp.synchronize_stream(wp.get_stream(name))
        torch.cuda.current_stream(torch.device(name)).synchronize()

    return wait


_warp_streams: dict = {}      # Warp's handles on torch's streams, by (device, CUDA stream handle)
_priority_streams: dict = {}  # the high-priority torch stream of each device
_in_priority: dict = {}       # device name -> Warp's handle on its priority stream, inside priority_stream


def torch_stream(device: str):
    """Warp's handle on torch's current stream of `device` (None on the CPU): estimators that mix
    torch and Warp launch there, in order with their torch work. Inside priority_stream, the block's
    stream without asking torch (whose query costs ~10 us of host time)."""
    if device == "cpu":
        return None
    handle = _in_priority.get(device)
    if handle is not None:
        return handle
    import torch

    stream = torch.cuda.current_stream(torch.device(device))
    key = (stream.device, stream.cuda_stream)    # the legacy default stream is handle 0 on every device
    handle = _warp_streams.get(key)
    if handle is None:
        handle = _warp_streams[key] = wp.stream_from_torch(stream)
    return handle


def on_torch_stream(device: str):
    """A context in which Warp works on torch's current stream of `device`: nothing to do on the CPU
    or inside priority_stream, whose block already set it."""
    if device == "cpu" or device in _in_priority:
        return contextlib.nullcontext()
    return wp.ScopedStream(torch_stream(device), sync_enter=False)


@contextlib.contextmanager
def priority_stream(device: str):
    """Within the block, torch's and Warp's current stream of `device` is a high-priority stream,
    ordered after the work queued on torch's stream before the block and before the work queued after
    it. The onboard autonomy runs there, so that its short kernels pass the plume's long ones
    (PlumeWorld.step_async, on a stream of default priority) instead of queueing behind them; the
    block must not switch torch's stream (torch_stream answers the block's). Nothing on the CPU."""
    if device == "cpu" or device in _in_priority:      # nothing, or already inside such a block
        yield
        return
    import torch

    dev = torch.device(device)
    outer = torch.cuda.current_stream(dev)
    inner = _priority_streams.get(dev)
    if inner is None:
        inner = _priority_streams[dev] = torch.cuda.Stream(dev, priority=-1)
    inner.wait_stream(outer)
    try:
        with torch.cuda.stream(inner):
            handle = _in_priority[device] = torch_stream(device)
            with wp.ScopedStream(handle, sync_enter=False):
                yield
    finally:
        _in_priority.pop(device, None)
        outer.wait_stream(inner)


def upload(x, device):
    """A copy of the numpy array x as a torch tensor on `device` (x may change after). On a GPU the
    copy is queued on torch's current stream without waiting for the work queued there: from
    pageable memory an asynchronous copy stages x at once (torch's non_blocking copy, the
    cudaMemcpyAsync that Warp's wp.copy makes too, at a third of Warp's host cost), where torch's
    blocking copy (torch.as_tensor(x, device=...)) synchronises the stream, so that the host would
    wait for the card's queue at each upload."""
    import numpy as np
    import torch

    host = torch.from_numpy(np.array(x, copy=True, order="C"))
    if torch.device(device).type == "cpu":
        return host
    return host.to(device, non_blocking=True)
