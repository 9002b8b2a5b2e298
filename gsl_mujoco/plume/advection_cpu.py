"""The CPU layout of the semi-Lagrangian advection (wind.py step 1) as a native C++ loop, one per
world (Warp's func_native): out(x) = u(x - dt u*), u* = u(x) (Euler) or u(x - dt/2 u(x)) (RK2),
trilinear sampling clamped to the grid, 0 in obstacles. The cell is native_cells.ADVECT_CELL, which
the GPU layout's advect kernel runs a cell per thread, so the field is bit-identical to the GPU
path's (tests/test_wind.py).

Why native: as for projection_cpu.py, Warp's CPU code reads arrays through run-time strides; here the
loop runs over contiguous z-columns of each world, without branches, so the compiler vectorises it
with gathers (-march=native, Warp's default CPU flags). Measured on this project's 2-core CPU
(AVX-512) at 64x32x32, per world: Euler 0.56 ms, RK2 1.05 ms; the scalar native loop took 1.3 and
3.1 ms, the GPU layout's advect kernel 2.0 ms (Euler).
"""
from __future__ import annotations

import warp as wp

from .native_cells import ADVECT_CELL, ADVECT_CONSTANTS, FIELD_POINTERS

wp.set_module_options({"enable_backward": False, "optimization_level": 3})

_ADVECT = ADVECT_CELL + r"""
const int nx = u.shape[1], ny = u.shape[2], nz = u.shape[3];
const int row = nz, plane = ny * nz;
const long world = (long)nx * plane;
""" + FIELD_POINTERS + ADVECT_CONSTANTS + r"""
// every cell is computed (obstacle cells backtrace their u = 0 to their own centre) and obstacle
// cells then set to 0: a loop without branches, which vectorises with gathers
for (int i = 0; i < nx; ++i)
  for (int j = 0; j < ny; ++j) {
    const int col = i * plane + j * row;
#pragma clang loop vectorize(assume_safety)
    for (int k = 0; k < nz; ++k)
      ADVECT_CELL(col + k, i, j, k)
  }
#undef ADVECT_CELL
#undef ADVECTED
#undef SAMPLE
"""


@wp.func_native(_ADVECT)
def _advect_world(u: wp.array4d(dtype=wp.vec3), solid: wp.array4d(dtype=wp.int32), h: wp.vec3, dt: float,
                  rk2: int, out: wp.array4d(dtype=wp.vec3), w: int):
    ...


@wp.kernel
def advect_planes(u: wp.array4d(dtype=wp.vec3), solid: wp.array4d(dtype=wp.int32), h: wp.vec3, dt: float,
                  rk2: int, out: wp.array4d(dtype=wp.vec3)):
    """wind_kernels.step_kernels' advect for world wp.tid() (launch over nworld, CPU); arrays contiguous."""
    _advect_world(u, solid, h, dt, rk2, out, wp.tid())
