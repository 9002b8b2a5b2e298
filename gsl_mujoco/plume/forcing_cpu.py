"""The CPU layout of the forcing (wind.py step 3) as a native C++ loop, one per world (Warp's
func_native): u <- keep[k] (u + relax (shear[k] m - u)), 0 in obstacles. The cell is
native_cells.FORCE_CELL, which the GPU layout's force kernel runs a cell per thread, so the field is
bit-identical to the GPU path's (tests/test_wind.py).

Why native: as for projection_cpu.py, Warp's CPU code reads arrays through run-time strides; here
the loop over each z-column is contiguous and vectorises. Measured on this project's 2-core CPU at
64x32x32, per world: 0.07 ms against 0.37 ms for the GPU layout's force kernel.
"""
from __future__ import annotations

import warp as wp

from .native_cells import FIELD_POINTERS, FORCE_CELL, FORCE_CONSTANTS

wp.set_module_options({"enable_backward": False, "optimization_level": 3})

_FORCE = FORCE_CELL + r"""
const int nx = u.shape[1], ny = u.shape[2], nz = u.shape[3];
const long columns = (long)nx * ny, world = columns * nz;
""" + FIELD_POINTERS + FORCE_CONSTANTS + r"""
for (long col = 0; col < columns; ++col) {
  const long c0 = col * nz;
  // out may alias u: each cell is read before it is written, and by no other iteration
#pragma clang loop vectorize(assume_safety)
  for (int k = 0; k < nz; ++k)
    FORCE_CELL(c0 + k, k)
}
#undef FORCE_CELL
#undef STORE_FORCED
"""


@wp.func_native(_FORCE)
def _force_world(u: wp.array4d(dtype=wp.vec3), mean: wp.array(dtype=wp.vec3), solid: wp.array4d(dtype=wp.int32),
                 shear: wp.array(dtype=float), keep: wp.array(dtype=float), relax: float,
                 out: wp.array4d(dtype=wp.vec3), w: int):
    ...


@wp.kernel
def force_planes(u: wp.array4d(dtype=wp.vec3), mean: wp.array(dtype=wp.vec3), solid: wp.array4d(dtype=wp.int32),
                 shear: wp.array(dtype=float), keep: wp.array(dtype=float), relax: float,
                 out: wp.array4d(dtype=wp.vec3)):
    """wind_kernels.step_kernels' force for world wp.tid() (launch over nworld, CPU); arrays contiguous, out may
    alias u."""
    _force_world(u, mean, solid, shear, keep, relax, out, wp.tid())
