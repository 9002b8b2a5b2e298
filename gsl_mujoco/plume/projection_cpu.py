"""The CPU layout of the Helmholtz-Hodge projection (wind.py step 4) as native C++ loops, one per
world (Warp's func_native): b = D u, the red-black SOR on L p = b, and u <- u - A G p. They make the
updates of wind_kernels.divergence, sor_sweep and subtract_gradient, in the same order and with the
same float32 arithmetic, so the fields are bit-identical to the GPU path's (tests/test_wind.py).

Why native: Warp's CPU code indexes arrays through run-time strides, which keeps the compiler from
vectorising. Here every kernel runs over whole x-planes as flat, unit-stride loops that vectorise;
the first and last rows of a plane (y = 0 and y = ny - 1), whose -y or +y neighbour index is
clamped, take a scalar loop. A +-z neighbour that falls in the next row has weight 0 (the ground is
CLOSED, the sky OPEN). The face weights are decoded from the face mask (the bits times 1/h or
1/h^2, the products the Warp kernels form). In the SOR:

* every cell of the plane is computed and only the cells of the sweep's colour are kept, so the
  loop has no stride 2 (the other half of the lanes is masked);
* a cell of one colour reads only cells of the other colour, which the sweep does not change, so
  the new values can go to a scratch row and be copied back after the loop; writing them in
  place stalls every load that overlaps the last store (measured: 2x slower);
* a world's working set (p, b, mask, 1/diag: 16 B per cell, 1 MB at 64x32x32) stays in a core's L2.

Measured on this project's 2-core CPU at 64x32x32, per world: the 25 SOR sweeps 2.3-2.8 ms against
6.2-6.4 ms in Warp's kernel language (the two interleaved), the divergence 0.23 against 0.50 ms,
the gradient correction 0.21 against 0.69 ms.
"""
from __future__ import annotations

import numpy as np
import warp as wp

wp.set_module_options({"enable_backward": False, "optimization_level": 3})

# Shapes and strides of one world (the arrays are contiguous) and the decoding of a face-mask bit.
_GRID = r"""
const int nx = mask.shape[1], ny = mask.shape[2], nz = mask.shape[3];
const long row = nz, plane = (long)ny * nz, world = (long)nx * plane;
#define BIT(M, D) ((float)(((M) >> (D)) & 1))
"""

def _every_cell(cell: str) -> str:
    """A loop over every cell of world w, plane by plane, calling the macro cell(C, XM, XP, YM, YP,
    ZM, ZP) with the flat indices of the cell and of its six neighbours (clamped to the grid)."""
    return r"""
for (int i = 0; i < nx; ++i) {
  const long ci = i * plane, cim = (i > 0 ? i - 1 : 0) * plane, cip = (i < nx - 1 ? i + 1 : nx - 1) * plane;
  for (long f = row; f < plane - row; ++f)
    CELL(ci + f, cim + f, cip + f, ci + f - row, ci + f + row, ci + f - 1, ci + f + 1)
  for (int j = 0; j < ny; j += ny - 1) {
    const long r = j * row, rm = (j > 0 ? j - 1 : 0) * row, rp = (j < ny - 1 ? j + 1 : ny - 1) * row;
    for (int k = 0; k < nz; ++k)
      CELL(ci + r + k, cim + r + k, cip + r + k, ci + rm + k, ci + rp + k, ci + r + (k > 0 ? k - 1 : 0),
           ci + r + (k < nz - 1 ? k + 1 : nz - 1))
  }
}
#undef CELL
#undef BIT
""".replace("CELL", cell)


# b = D u (wind_kernels.divergence_at): per axis the FLUID face means and the OPEN faces' own values.
_DIVERGENCE = _GRID + r"""
const float hx = inv_h[0], hy = inv_h[1], hz = inv_h[2];
const float* U = (const float*)u.data + 3 * w * world;
const int* M = mask.data + w * world;
float* D = div.data + w * world;
#define DIV_CELL(C, XM, XP, YM, YP, ZM, ZP) { \
  const int m = M[C]; const float* uc = U + 3 * (C); \
  const float fpx = BIT(m, 1) * (0.5f * (uc[0] + U[3 * (XP)])) + BIT(m, 9) * uc[0]; \
  const float fpy = BIT(m, 3) * (0.5f * (uc[1] + U[3 * (YP) + 1])) + BIT(m, 11) * uc[1]; \
  const float fpz = BIT(m, 5) * (0.5f * (uc[2] + U[3 * (ZP) + 2])) + BIT(m, 13) * uc[2]; \
  const float fmx = BIT(m, 0) * (0.5f * (uc[0] + U[3 * (XM)])) + BIT(m, 8) * uc[0]; \
  const float fmy = BIT(m, 2) * (0.5f * (uc[1] + U[3 * (YM) + 1])) + BIT(m, 10) * uc[1]; \
  const float fmz = BIT(m, 4) * (0.5f * (uc[2] + U[3 * (ZM) + 2])) + BIT(m, 12) * uc[2]; \
  const float d = ((0.0f + (fpx - fmx) * hx) + (fpy - fmy) * hy) + (fpz - fmz) * hz; \
  D[C] = m == 0 ? 0.0f : d; }
""" + _every_cell("DIV_CELL")

# `iterations` red-black SOR sweeps of L p = b (wind_kernels.sor_update), from the pressure p holds.
_SOLVE = _GRID + r"""
float* P = p.data + w * world;
const float* Bw = b.data + w * world;
const int* Mw = mask.data + w * world;
const float* Dw = inv_diag.data + w * world;
float* __restrict__ fresh = scratch.data + w * plane;
const float hx = inv_h2[0], hy = inv_h2[1], hz = inv_h2[2];
#define SOR_ACC(M, PIM, PIP, PJM, PJP, PKM, PKP) \
  (BIT(M, 0) * hx * (PIM) + BIT(M, 1) * hx * (PIP) + BIT(M, 2) * hy * (PJM) + BIT(M, 3) * hy * (PJP) \
   + BIT(M, 4) * hz * (PKM) + BIT(M, 5) * hz * (PKP))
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
#undef BIT
"""


# u <- u - A G p (wind_kernels.cell_grad): per axis the mean of the two face gradients.
_GRADIENT = _GRID + r"""
const float hx = inv_h[0], hy = inv_h[1], hz = inv_h[2];
float* U = (float*)u.data + 3 * w * world;
const float* P = p.data + w * world;
const int* M = mask.data + w * world;
#define GRAD_CELL(C, XM, XP, YM, YP, ZM, ZP) { \
  const int m = M[C]; const float pc = P[C]; float* uc = U + 3 * (C); \
  const float sx = (BIT(m, 0) - BIT(m, 1)) + 2.0f * (BIT(m, 8) - BIT(m, 9)); \
  const float sy = (BIT(m, 2) - BIT(m, 3)) + 2.0f * (BIT(m, 10) - BIT(m, 11)); \
  const float sz = (BIT(m, 4) - BIT(m, 5)) + 2.0f * (BIT(m, 12) - BIT(m, 13)); \
  const float gx = (BIT(m, 1) * P[XP] - BIT(m, 0) * P[XM]) + sx * pc; \
  const float gy = (BIT(m, 3) * P[YP] - BIT(m, 2) * P[YM]) + sy * pc; \
  const float gz = (BIT(m, 5) * P[ZP] - BIT(m, 4) * P[ZM]) + sz * pc; \
  const float ux = uc[0] - 0.5f * (hx * gx), uy = uc[1] - 0.5f * (hy * gy), uz = uc[2] - 0.5f * (hz * gz); \
  if (m != 0) { uc[0] = ux; uc[1] = uy; uc[2] = uz; } }
""" + _every_cell("GRAD_CELL")


@wp.func_native(_DIVERGENCE)
def _divergence_world(u: wp.array4d(dtype=wp.vec3), mask: wp.array4d(dtype=wp.int32), inv_h: wp.vec3,
                      div: wp.array4d(dtype=float), w: int):
    ...


@wp.kernel
def divergence_planes(u: wp.array4d(dtype=wp.vec3), mask: wp.array4d(dtype=wp.int32), inv_h: wp.vec3,
                      div: wp.array4d(dtype=float)):
    """div = D u of world wp.tid() (launch over nworld, CPU), 0 where the mask is 0."""
    _divergence_world(u, mask, inv_h, div, wp.tid())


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


@wp.func_native(_GRADIENT)
def _gradient_world(u: wp.array4d(dtype=wp.vec3), p: wp.array4d(dtype=float), mask: wp.array4d(dtype=wp.int32),
                    inv_h: wp.vec3, w: int):
    ...


@wp.kernel
def subtract_gradient_planes(u: wp.array4d(dtype=wp.vec3), p: wp.array4d(dtype=float),
                             mask: wp.array4d(dtype=wp.int32), inv_h: wp.vec3):
    """u <- u - A G p in world wp.tid() (launch over nworld, CPU); cells with mask 0 keep u."""
    _gradient_world(u, p, mask, inv_h, wp.tid())


def jk_parity(ny: int, nz: int, device: str) -> wp.array:
    """(j + k) & 1 over one x-plane, flattened, as sor_solve_planes reads it."""
    j, k = np.meshgrid(np.arange(ny), np.arange(nz), indexing="ij")
    return wp.array(((j + k) & 1).reshape(-1).astype(np.int32), dtype=wp.int32, device=device)
