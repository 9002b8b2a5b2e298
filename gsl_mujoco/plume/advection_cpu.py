"""The CPU layout of the semi-Lagrangian advection (wind.py step 1) as a native C++ loop, one per
world (Warp's func_native): out(x) = u(x - dt u*), u* = u(x) (Euler) or u(x - dt/2 u(x)) (RK2),
trilinear sampling clamped to the grid, 0 in obstacles. The same float32 operations in the same
order as wind_kernels.step_kernels' advect with grid.sample_vec3, so the field is bit-identical to the
GPU path's (tests/test_wind.py).

Why native: as for projection_cpu.py, Warp's CPU code reads arrays through run-time strides; here the
loop runs over contiguous z-columns of each world, without branches, so the compiler vectorises it
with gathers (-march=native, Warp's default CPU flags). Measured on this project's 2-core CPU
(AVX-512) at 64x32x32, per world: Euler 0.56 ms, RK2 1.05 ms; the scalar native loop took 1.3 and
3.1 ms, the GPU layout's advect kernel 2.0 ms (Euler).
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
// grid.sample_vec3: (v0, v1, v2) = u at the point (px, py, pz), trilinear, clamped to the grid
auto sample = [&](float px, float py, float pz, float& v0, float& v1, float& v2) {
  const float x = wp::clamp(px / hx - 0.5f, 0.0f, mx);
  const float y = wp::clamp(py / hy - 0.5f, 0.0f, my);
  const float z = wp::clamp(pz / hz - 0.5f, 0.0f, mz);
  int i0 = (int)wp::floor(x); i0 = i0 < nx - 2 ? i0 : nx - 2;
  int j0 = (int)wp::floor(y); j0 = j0 < ny - 2 ? j0 : ny - 2;
  int k0 = (int)wp::floor(z); k0 = k0 < nz - 2 ? k0 : nz - 2;
  const float fx = x - (float)i0, fy = y - (float)j0, fz = z - (float)k0;
  const float* __restrict__ q = U + 3 * (i0 * plane + j0 * row + k0);
  auto lerp3 = [&](int a) {
    const float c00 = q[a] * (1.0f - fx) + q[di + a] * fx;
    const float c10 = q[dj + a] * (1.0f - fx) + q[di + dj + a] * fx;
    const float c01 = q[dk + a] * (1.0f - fx) + q[di + dk + a] * fx;
    const float c11 = q[dj + dk + a] * (1.0f - fx) + q[di + dj + dk + a] * fx;
    const float e0 = c00 * (1.0f - fy) + c10 * fy;
    const float e1 = c01 * (1.0f - fy) + c11 * fy;
    return e0 * (1.0f - fz) + e1 * fz;
  };
  v0 = lerp3(0); v1 = lerp3(1); v2 = lerp3(2);
};
// every cell is computed (obstacle cells backtrace their u = 0 to their own centre) and obstacle
// cells then set to 0: a loop without branches, which vectorises with gathers
for (int i = 0; i < nx; ++i)
  for (int j = 0; j < ny; ++j) {
    const long col = i * plane + j * row;
    const float x = ((float)i + 0.5f) * hx, y = ((float)j + 0.5f) * hy;
#pragma clang loop vectorize(assume_safety)
    for (int k = 0; k < nz; ++k) {
      const long c = col + k;
      const float z = ((float)k + 0.5f) * hz;
      float b0 = U[3 * c], b1 = U[3 * c + 1], b2 = U[3 * c + 2];
      if (rk2 != 0) {
        const float half = 0.5f * dt;
        sample(x - half * b0, y - half * b1, z - half * b2, b0, b1, b2);
      }
      float v0, v1, v2;
      sample(x - dt * b0, y - dt * b1, z - dt * b2, v0, v1, v2);
      const bool fluid = S[c] == 0;
      O[3 * c] = fluid ? v0 : 0.0f;
      O[3 * c + 1] = fluid ? v1 : 0.0f;
      O[3 * c + 2] = fluid ? v2 : 0.0f;
    }
  }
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
