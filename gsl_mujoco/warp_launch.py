"""Kernel launches at a fraction of wp.launch's host time, for the onboard autonomy's small batches.

A batched step of a few worlds is bound by the host (PERFORMANCE.md, session 25): wp.launch spends
~15 us of Python a launch (module lookup, argument checks and packing), and a torch tensor wrapped
as a wp.array (wp.from_torch) another ~10 us an argument. `launch` records each kernel's launch once
per device, block size and thread (Warp's wp.Launch), then replays it after setting only the
arguments that changed (a tensor that is the one of the last launch, where it lay then, is not
looked at again); a torch tensor goes over as Warp's array descriptor, checked here against the
kernel's argument type (dtype, dimensions, item shape, device), as wp.launch would check a wp.array.
One launch of five arguments: ~8 us of host time on this CPU against ~68 through wp.from_torch
wrappers, ~10 against ~57 on an H100's host (bench/launch_overhead.py).
"""
from __future__ import annotations

import threading

import numpy as np
import torch
import warp as wp
from warp._src.types import array_t

_commands: dict = {}     # (kernel, device alias, block_dim, thread) -> _Command
_specs: dict = {}        # kernel -> per argument, _ArraySpec or None (not an array)


class _ArraySpec:
    """What a torch tensor or numpy array must be to stand for one array argument of a kernel."""

    __slots__ = ("label", "ndim", "inner", "torch_dtype", "numpy_dtype", "itemsize")

    def __init__(self, arg):
        dtype = arg.type.dtype
        self.label, self.ndim = arg.label, arg.type.ndim
        self.inner = tuple(getattr(dtype, "_shape_", ()))
        scalar = getattr(dtype, "_wp_scalar_type_", dtype)
        self.torch_dtype, self.numpy_dtype = wp.dtype_to_torch(scalar), np.dtype(wp.dtype_to_numpy(scalar))
        self.itemsize = self.numpy_dtype.itemsize

    def descriptor(self, kernel, a, on_cuda: bool) -> array_t:
        """Warp's descriptor of the tensor or array a as this argument (it keeps a alive)."""
        if isinstance(a, np.ndarray):
            matches, ptr, strides, where = a.dtype == self.numpy_dtype and not on_cuda, a.ctypes.data, a.strides, "cpu"
        else:
            matches, ptr, where = a.dtype == self.torch_dtype and a.is_cuda == on_cuda, a.data_ptr(), a.device
            strides = tuple(s * self.itemsize for s in a.stride())
        ndim, inner, shape = self.ndim, self.inner, a.shape
        if not matches or len(shape) != ndim + len(inner) or (inner and (
                tuple(shape[ndim:]) != inner or strides[-1] != self.itemsize
                or (len(inner) == 2 and strides[-2] != inner[1] * self.itemsize))):
            raise TypeError(
                f"kernel {kernel.key}: argument {self.label} is {type(a).__name__} of {a.dtype}, shape "
                f"{tuple(shape)} on {where}; it needs {self.torch_dtype} with {ndim} dimensions"
                + (f" of contiguous {inner} items" if inner else "") + (" on a GPU" if on_cuda else " on the CPU"))
        d = array_t(ptr, 0, ndim, shape, strides)
        d._ref = a
        return d


def _arg_specs(kernel) -> list:
    specs = _specs.get(kernel)
    if specs is None:
        specs = _specs[kernel] = [_ArraySpec(a) if wp.types.is_array(a.type) else None for a in kernel.adj.args]
    return specs


class _Command:
    """A recorded launch, the arguments and dimensions it was last given, and where each tensor among
    them lay (the launch holds its module's executable, which stays loaded, even if Warp rebuilds the
    module for a kernel added later)."""

    __slots__ = ("launch", "args", "dim", "where")

    def __init__(self, launch, args, dim):
        self.launch, self.args, self.dim = launch, args, dim
        self.where = [_where(a) for a in args]


def _where(a):
    """A tensor's memory, shape and strides (None for anything else): while the same tensor lies
    where it lay, its descriptor stays valid."""
    return (a.data_ptr(), a.shape, a.stride()) if isinstance(a, torch.Tensor) else None


def _same(a, b) -> bool:
    """Whether the argument a can stay packed as b was (the same object, or an equal number)."""
    return a is b or (type(a) is type(b) and type(a) in (int, float, bool) and a == b)


def launch(kernel, dim, args, device, block_dim: int | None = None, stream=None) -> None:
    """wp.launch(kernel, dim, inputs=args, device=device, block_dim=block_dim) on `stream` (Warp's
    current stream of the device if None); an array argument may be a torch tensor or (on the CPU) a
    numpy array. With block_dim, dim gets the block's lanes as a last dimension, as wp.launch_tiled
    does. Nothing is launched where dim has no thread."""
    device = wp.get_device(device)
    dims = tuple(int(d) for d in dim) if isinstance(dim, (tuple, list)) else (int(dim),)
    if block_dim is not None:
        dims = (*dims, int(block_dim))
    if 0 in dims:
        return
    specs = _arg_specs(kernel)
    if len(args) != len(specs):
        raise TypeError(f"kernel {kernel.key} takes {len(specs)} arguments, {len(args)} given")
    on_cuda = device.is_cuda
    key = (kernel, device.alias, block_dim, threading.get_ident())     # a thread's launches are its own
    command = _commands.get(key)
    if command is None:
        packed = [spec.descriptor(kernel, a, on_cuda) if spec is not None and isinstance(a, (torch.Tensor, np.ndarray))
                  else a for spec, a in zip(specs, args)]
        recorded = wp.launch(kernel, dim=dims, inputs=packed, device=device, block_dim=block_dim, record_cmd=True)
        command = _commands[key] = _Command(recorded, list(args), dims)
    else:
        cmd = command.launch
        if dims != command.dim:
            cmd.set_dim(dims)
            command.dim = dims
        last, where = command.args, command.where
        for i, (spec, a) in enumerate(zip(specs, args)):
            if spec is not None and isinstance(a, (torch.Tensor, np.ndarray)):
                here = _where(a)
                if a is not last[i] or here is None or here != where[i]:
                    cmd.set_param_at_index_from_ctype(i, spec.descriptor(kernel, a, on_cuda))
                    where[i] = here
            elif not _same(a, last[i]):
                cmd.set_param_at_index(i, a)
                where[i] = None
            last[i] = a
    command.launch.launch(stream)
