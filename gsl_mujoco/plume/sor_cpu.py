"""The CPU path of the red-black SOR of the projection (wind.py step 4), as one native C++ loop per
world (Warp's func_native): the updates of wind_kernels.sor_sweep, in the same colour order and with
the same float32 arithmetic, so the fields are bit-identical to the GPU path's (tests/test_wind.py).

Why native: Warp's CPU code indexes arrays through run-time strides, which keeps the compiler from
vectorising the sweep. Here each colour sweep runs over whole x-planes as flat, unit-stride loops
that vectorise:

* every cell of the plane is computed and only the cells of the sweep's colour are kept, so the
  loop has no stride 2 (the other half of the lanes is masked);
* a cell of one colour reads only cells of the other colour, which the sweep does not change, so
  the new values can go to a scratch row and be copied back after the loop; writing them in
  place stalls every load that overlaps the last store (measured: 2x slower);
* the neighbour weights are decoded from the face mask (bit x 1/h^2, the products sor_weights
  forms), so a world's working set (p, b, mask, 1/diag: 16 B per cell, 1 MB at 64x32x32) stays in
  a core's L2 cache.

The first and last rows of a plane (y = 0 and y = ny - 1), whose -y or +y neighbour is clamped, take
a scalar loop. Measured on this project's 2-core CPU at 64x32x32: one world's 25 sweeps take
2.3-2.8 ms against 6.2-6.4 ms in Warp's kernel language (the two interleaved); the projection phase
of `gsl bench plume` 3.5 against 7.6 ms.
"""
from __future__ import annotations

import numpy as np
import warp as wp

wp.set_module_options({"enable_backward": False, "optimization_level": 3})

_SOLVE = r"""
const int nx = p.shape[1], ny = p.shape[2], nz = p.shape[3];
const long row = nz, plane = (long)ny * nz, world = (long)nx * plane;
float* P = p.data + w * world;
const float* Bw = b.data + w * world;
const int* Mw = mask.data + w * world;
const float* Dw = inv_diag.data + w * world;
float* __restrict__ fresh = scratch.data + w * plane;
const float hx = inv_h2[0], hy = inv_h2[1], hz = inv_h2[2];
#define SOR_ACC(M, PIM, PIP, PJM, PJP, PKM, PKP) \
  ((float)(((M) >> 0) & 1) * hx * (PIM) + (float)(((M) >> 1) & 1) * hx * (PIP) \
   + (float)(((M) >> 2) & 1) * hy * (PJM) + (float)(((M) >> 3) & 1) * hy * (PJP) \
   + (float)(((M) >> 4) & 1) * hz * (PKM) + (float)(((M) >> 5) & 1) * hz * (PKP))
for (int it = 0; it < iterations; ++it)
  for (int colour = 0; colour < 2; ++colour)
    for (int i = 0; i < nx; ++i) {
      float* __restrict__ pc = P + i * plane;
      const float* __restrict__ pim = P + (i > 0 ? i - 1 : 0) * plane;
      const float* __restrict__ pip = P + (i < nx - 1 ? i + 1 : nx - 1) * plane;
      const float* __restrict__ bp = Bw + i * plane;
      const int* __restrict__ mp = Mw + i * plane;
      const float* __restrict__ dp = Dw + i * plane;
      const int parity = (i + colour) & 1;
      // rows 1 .. ny-2: the +-y and +-z neighbours are f +- row and f +- 1 (a +-z neighbour that
      // falls in the next row has weight 0: the ground is CLOSED and the sky OPEN)
      for (long f = row; f < plane - row; ++f) {
        const int m = mp[f];
        const float acc = SOR_ACC(m, pim[f], pip[f], pc[f - row], pc[f + row], pc[f - 1], pc[f + 1]);
        const float old = pc[f];
        const float upd = old + omega * ((acc - bp[f]) * dp[f] - old);
        fresh[f] = (jk_parity[f] == parity && dp[f] > 0.0f) ? upd : old;
      }
      for (long f = row; f < plane - row; ++f) pc[f] = fresh[f];
      for (int j = 0; j < ny; j += ny - 1) {
        const long r = j * row, rm = (j > 0 ? j - 1 : 0) * row, rp = (j < ny - 1 ? j + 1 : ny - 1) * row;
        for (int k = (i + j + colour) & 1; k < nz; k += 2) {
          const long f = r + k;
          if (dp[f] > 0.0f) {
            const int m = mp[f];
            const float acc = SOR_ACC(m, pim[f], pip[f], pc[rm + k], pc[rp + k], pc[r + (k > 0 ? k - 1 : 0)],
                                      pc[r + (k < nz - 1 ? k + 1 : nz - 1)]);
            const float old = pc[f];
            pc[f] = old + omega * ((acc - bp[f]) * dp[f] - old);
          }
        }
      }
    }
#undef SOR_ACC
"""


@wp.func_native(_SOLVE)
def _solve_world(p: wp.array4d(dtype=float), b: wp.array4d(dtype=float), mask: wp.array4d(dtype=wp.int32),
                 inv_diag: wp.array4d(dtype=float), jk_parity: wp.array(dtype=wp.int32),
                 scratch: wp.array2d(dtype=float), inv_h2: wp.vec3, omega: float, iterations: int, w: int):
    ...


@wp.kernel
def sor_solve_planes(p: wp.array4d(dtype=float), b: wp.array4d(dtype=float), mask: wp.array4d(dtype=wp.int32),
                     inv_diag: wp.array4d(dtype=float), jk_parity: wp.array(dtype=wp.int32),
                     scratch: wp.array2d(dtype=float), inv_h2: wp.vec3, omega: float, iterations: int):
    """`iterations` red-black SOR sweeps of L p = b for world wp.tid() (launch over nworld, CPU):
    jk_parity[j nz + k] = (j + k) & 1, scratch (nworld, ny nz); arrays contiguous."""
    _solve_world(p, b, mask, inv_diag, jk_parity, scratch, inv_h2, omega, iterations, wp.tid())


def jk_parity(ny: int, nz: int, device: str) -> wp.array:
    """(j + k) & 1 over one x-plane, flattened, as sor_solve_planes reads it."""
    j, k = np.meshgrid(np.arange(ny), np.arange(nz), indexing="ij")
    return wp.array(((j + k) & 1).reshape(-1).astype(np.int32), dtype=wp.int32, device=device)
