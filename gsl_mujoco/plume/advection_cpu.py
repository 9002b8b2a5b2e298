"""The CPU layout of the semi-Lagrangian advection (wind.py step 1) as a native C++ loop, one per
world (Warp's func_native): out(x) = u(x - dt u*), u* = u(x) (Euler) or u(x - dt/2 u(x)) (RK2),
trilinear sampling clamped to the grid, 0 in obstacles. The same float32 operations in the same
order as wind_kernels.advect with grid.sample_vec3, so the field is bit-identical to the GPU path's
(tests/test_wind.py).

Why native: as for projection_cpu.py, Warp's CPU code reads arrays through run-time strides; here the
loop runs over contiguous z-columns of each world. The trilinear gathers do not vectorise, so the
gain is smaller than the projection's. Measured on this project's 2-core CPU at 64x32x32, Euler,
per world: 1.4-1.5 ms against 2.0 ms for wind_kernels.advect.
"""
from __future__ import annotations

import warp as wp

wp.set_module_options({"enable_backward": False, "optimization_level": 3})

_ADVECT = r"""
const int nx = u.shape[1], ny = u.shape[2], nz = u.shape[3];
const long row = nz, plane = (long)ny * nz, world = (long)nx * plane;
const float* __restrict__ U = (const float*)u.data + 3 * w * world;
const int* __restrict__ S = solid.data + w * world;
float* __restrict__ O = (float*)out.data + 3 * w * world;
const float hx = h[0], hy = h[1], hz = h[2];
const float mx = (float)(nx - 1), my = (float)(ny - 1), mz = (float)(nz - 1);
const long di = 3 * plane, dj = 3 * row, dk = 3;
// grid.sample_vec3: v = u at the point (px, py, pz), trilinear, clamped to the grid
auto sample = [&](float px, float py, float pz, float* v) {
  const float x = wp::clamp(px / hx - 0.5f, 0.0f, mx);
  const float y = wp::clamp(py / hy - 0.5f, 0.0f, my);
  const float z = wp::clamp(pz / hz - 0.5f, 0.0f, mz);
  int i0 = (int)wp::floor(x); i0 = i0 < nx - 2 ? i0 : nx - 2;
  int j0 = (int)wp::floor(y); j0 = j0 < ny - 2 ? j0 : ny - 2;
  int k0 = (int)wp::floor(z); k0 = k0 < nz - 2 ? k0 : nz - 2;
  const float fx = x - (float)i0, fy = y - (float)j0, fz = z - (float)k0;
  const float* __restrict__ q = U + 3 * (i0 * plane + j0 * row + k0);
  for (int a = 0; a < 3; ++a) {
    const float c00 = q[a] * (1.0f - fx) + q[di + a] * fx;
    const float c10 = q[dj + a] * (1.0f - fx) + q[di + dj + a] * fx;
    const float c01 = q[dk + a] * (1.0f - fx) + q[di + dk + a] * fx;
    const float c11 = q[dj + dk + a] * (1.0f - fx) + q[di + dj + dk + a] * fx;
    const float e0 = c00 * (1.0f - fy) + c10 * fy;
    const float e1 = c01 * (1.0f - fy) + c11 * fy;
    v[a] = e0 * (1.0f - fz) + e1 * fz;
  }
};
for (int i = 0; i < nx; ++i)
  for (int j = 0; j < ny; ++j)
    for (int k = 0; k < nz; ++k) {
      const long c = i * plane + j * row + k;
      float* o = O + 3 * c;
      if (S[c] != 0) { o[0] = 0.0f; o[1] = 0.0f; o[2] = 0.0f; continue; }
      const float x = ((float)i + 0.5f) * hx, y = ((float)j + 0.5f) * hy, z = ((float)k + 0.5f) * hz;
      float back[3] = {U[3 * c], U[3 * c + 1], U[3 * c + 2]};
      if (rk2 != 0) {
        const float half = 0.5f * dt;
        sample(x - half * back[0], y - half * back[1], z - half * back[2], back);
      }
      sample(x - dt * back[0], y - dt * back[1], z - dt * back[2], o);
    }
"""


@wp.func_native(_ADVECT)
def _advect_world(u: wp.array4d(dtype=wp.vec3), solid: wp.array4d(dtype=wp.int32), h: wp.vec3, dt: float,
                  rk2: int, out: wp.array4d(dtype=wp.vec3), w: int):
    ...


@wp.kernel
def advect_planes(u: wp.array4d(dtype=wp.vec3), solid: wp.array4d(dtype=wp.int32), h: wp.vec3, dt: float,
                  rk2: int, out: wp.array4d(dtype=wp.vec3)):
    """wind_kernels.advect for world wp.tid() (launch over nworld, CPU); arrays contiguous."""
    _advect_world(u, solid, h, dt, rk2, out, wp.tid())
