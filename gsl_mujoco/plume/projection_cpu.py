"""The CPU layout of the Helmholtz-Hodge projection (wind.py step 4) as native C++ loops, one per
world (Warp's func_native): b = D u, the red-black SOR on L p = b, and u <- u - A G p. The divergence
and the gradient correction run native_cells' DIV_CELL and GRAD_CELL, which the GPU layout's kernels
run a cell per thread, and the SOR makes the updates of wind_kernels.sweep_group in the same order
and with the same float32 arithmetic, so the fields are bit-identical to the GPU path's
(tests/test_wind.py).

Why native: Warp's CPU code indexes arrays through run-time strides, which keeps the compiler from
vectorising. Here the divergence and the gradient correction run over whole x-planes as flat,
unit-stride loops that vectorise; the first and last rows of a plane (y = 0 and y = ny - 1), whose
-y or +y neighbour index is clamped, take a scalar loop. A +-z neighbour that falls in the next row
has weight 0 (the ground is CLOSED, the sky OPEN). The face weights are decoded from the face mask
(the bits times 1/h or 1/h^2, the products the Warp kernels form).

The SOR runs in a colour-split layout (_SPLIT): each colour's cells of a row are contiguous, so a
half-sweep computes only the cells of its colour, in unit-stride loops that read only the other
colour (which it does not change) and so vectorise with the stores in place. p and b are split at
the start of a solve and p merged back at its end (0.05 ms per world); the mask and 1/diag once per
reset. A clamped neighbour (weight 0) is read from a different cell than in the natural layout; the
product is still +-0, so a sum can differ at most in the sign of an all-zero sum. A world's working
set (p, b, mask, 1/diag split: 16 B per cell, 1 MB at 64x32x32) stays in a core's L2.

Measured on this project's 2-core CPU at 64x32x32, per world: the 25 SOR sweeps 1.2-1.3 ms (2.3 ms
with both colours computed in the natural layout and half the lanes kept, 6.2-6.4 ms in Warp's kernel
language), the divergence 0.23 against 0.50 ms, the gradient correction 0.21 against 0.69 ms.
"""
from __future__ import annotations

import warp as wp

from .native_cells import BIT, DIV_CELL, GRAD_CELL
from .wind_kernels import split_part

wp.set_module_options({"enable_backward": False, "optimization_level": 3})

# Shapes and strides of one world (the arrays are contiguous) and the decoding of a face-mask bit.
_GRID = r"""
const int nx = mask.shape[1], ny = mask.shape[2], nz = mask.shape[3];
const long row = nz, plane = (long)ny * nz, world = (long)nx * plane;
""" + BIT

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


# b = D u (native_cells.DIV_CELL).
_DIVERGENCE = _GRID + DIV_CELL + r"""
const float hx = inv_h[0], hy = inv_h[1], hz = inv_h[2];
const float* U = (const float*)u.data + 3 * w * world;
const int* M = mask.data + w * world;
float* D = div.data + w * world;
""" + _every_cell("DIV_CELL")

# The colour-split layout of the SOR: colour c of row (i, j) holds the cells k = 2 m + s, m < nh,
# s = (i + j + c) & 1. Within a colour's x-plane the rows are grouped by the parity of j (even j
# first: row (i, j) is stored as row R(j) = (j & 1) nh_y + j / 2 of the plane, nh_y = ceil(ny / 2)),
# so that across a group s is one value and every neighbour is at one offset: a cell's +-x neighbours
# are at the same place in the other colour's neighbouring planes, its +-y neighbours in the other
# group of the other colour's plane (rows R(j +- 1)), its -z and +z neighbours at m - 1 + s and
# m + s of the other colour's row. A half-sweep thus runs one unit-stride loop per plane and group
# (ny nh / 2 cells) instead of one per row (nh cells). Pads (odd nz) and the guard before and after
# each colour hold 0 with 1/diag = 0, so they are never updated; the neighbours read across a group's
# or a plane's edge have weight 0 (the faces there are not FLUID). EACH_SPLIT(COPY) calls COPY(natural
# index, split index, c) for every cell, a row at a time (even k: colour (i + j) & 1).
_SPLIT = _GRID + r"""
const int nh = (nz + 1) / 2;
const int nhy = (ny + 1) / 2;                          // rows of even j in a plane
const long hrow = nh, hplane = (long)ny * nh, hworld = (long)nx * hplane, part = hworld + 2;
#define ROW(J) ((long)(((J) & 1) * nhy + ((J) >> 1)))
float* S = split.data + w * 6 * part;
float* X[2] = {S + 1, S + part + 1};                  // p of each colour
float* SB[2] = {S + 2 * part + 1, S + 3 * part + 1};  // b
float* SD[2] = {S + 4 * part + 1, S + 5 * part + 1};  // 1 / diag
int* MS[2] = {split_mask.data + w * 2 * part + 1, split_mask.data + w * 2 * part + part + 1};   // face mask
#define EACH_SPLIT(COPY) \
  for (int i = 0; i < nx; ++i) for (int j = 0; j < ny; ++j) { \
    const long nat = i * plane + j * row, sp = i * hplane + ROW(j) * hrow; const int c0 = (i + j) & 1; \
    _Pragma("clang loop vectorize(assume_safety)") \
    for (int m = 0; m < nz / 2; ++m) { COPY(nat + 2 * m, sp + m, c0) COPY(nat + 2 * m + 1, sp + m, 1 - c0) } \
    if (nz & 1) COPY(nat + nz - 1, sp + nz / 2, c0) }
"""

# Once per reset: the face mask and 1/diag in the colour-split layout.
_SPLIT_STATIC = _SPLIT + r"""
const int* Mw = mask.data + w * world;
const float* Dw = inv_diag.data + w * world;
#define STATIC_COPY(N, P, C) { SD[C][P] = Dw[N]; MS[C][P] = Mw[N]; }
EACH_SPLIT(STATIC_COPY)
#undef STATIC_COPY
#undef EACH_SPLIT
#undef ROW
#undef BIT
"""

# `iterations` red-black SOR sweeps of L p = b (wind_kernels.sor_kernels), from the pressure p holds:
# p and b into the split layout, the sweeps, p back.
_SOLVE = _SPLIT + r"""
float* P = p.data + w * world;
const float* Bw = b.data + w * world;
#define IN_COPY(N, Q, C) { X[C][Q] = P[N]; SB[C][Q] = Bw[N]; }
#define OUT_COPY(N, Q, C) { P[N] = X[C][Q]; }
EACH_SPLIT(IN_COPY)
const float hx = inv_h2[0], hy = inv_h2[1], hz = inv_h2[2];
for (int it = 0; it < iterations; ++it)
  for (int c = 0; c < 2; ++c)
    for (int i = 0; i < nx; ++i) {
      const long pi = i * hplane, pim = (i > 0 ? i - 1 : 0) * hplane, pip = (i < nx - 1 ? i + 1 : nx - 1) * hplane;
      for (int g = 0; g < 2; ++g) {                    // the rows of even j, then of odd j
        const long r = pi + g * nhy * hrow, n = (g == 0 ? nhy : ny / 2) * hrow;
        // rows R(j - 1) - R(j) and R(j + 1) - R(j) across the group, in cells
        const long dym = (g == 0 ? nhy - 1 : -nhy) * hrow, dyp = (g == 0 ? nhy : 1 - nhy) * hrow;
        const float* O = X[1 - c];
        const float *om = O + pim - pi + r, *op = O + pip - pi + r, *ojm = O + r + dym, *ojp = O + r + dyp;
        const int s = (i + g + c) & 1;
        const float *okm = O + r - 1 + s, *okp = O + r + s;
        float* x = X[c] + r;
        const float *bb = SB[c] + r, *dd = SD[c] + r;
        const int* mm = MS[c] + r;
        // colour c is written, only the other colour read: no two iterations touch the same cell
#pragma clang loop vectorize(assume_safety)
        for (long m = 0; m < n; ++m) {
          const int mk = mm[m];
          const float acc = ((((BIT(mk, 0) * hx * om[m] + BIT(mk, 1) * hx * op[m]) + BIT(mk, 2) * hy * ojm[m])
                              + BIT(mk, 3) * hy * ojp[m]) + BIT(mk, 4) * hz * okm[m]) + BIT(mk, 5) * hz * okp[m];
          const float old = x[m];
          const float upd = old + omega * ((acc - bb[m]) * dd[m] - old);
          x[m] = dd[m] > 0.0f ? upd : old;
        }
      }
    }
EACH_SPLIT(OUT_COPY)
#undef IN_COPY
#undef OUT_COPY
#undef EACH_SPLIT
#undef ROW
#undef BIT
"""


# u <- u - A G p (native_cells.GRAD_CELL).
_GRADIENT = _GRID + GRAD_CELL + r"""
const float hx = inv_h[0], hy = inv_h[1], hz = inv_h[2];
float* U = (float*)u.data + 3 * w * world;
float* V = U;                                          // in place
const float* P = p.data + w * world;
const int* M = mask.data + w * world;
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


@wp.func_native(_SPLIT_STATIC)
def _split_static_world(mask: wp.array4d(dtype=wp.int32), inv_diag: wp.array4d(dtype=float),
                        split: wp.array2d(dtype=float), split_mask: wp.array2d(dtype=wp.int32), w: int):
    ...


@wp.kernel
def sor_split_static(mask: wp.array4d(dtype=wp.int32), inv_diag: wp.array4d(dtype=float),
                     split: wp.array2d(dtype=float), split_mask: wp.array2d(dtype=wp.int32)):
    """The face mask and 1/diag of world wp.tid() into sor_solve_planes' colour-split scratch (once
    per reset; launch over nworld, CPU)."""
    _split_static_world(mask, inv_diag, split, split_mask, wp.tid())


@wp.func_native(_SOLVE)
def _solve_world(p: wp.array4d(dtype=float), b: wp.array4d(dtype=float), mask: wp.array4d(dtype=wp.int32),
                 split: wp.array2d(dtype=float), split_mask: wp.array2d(dtype=wp.int32), inv_h2: wp.vec3,
                 omega: float, iterations: int, w: int):
    ...


@wp.kernel
def sor_solve_planes(p: wp.array4d(dtype=float), b: wp.array4d(dtype=float), mask: wp.array4d(dtype=wp.int32),
                     split: wp.array2d(dtype=float), split_mask: wp.array2d(dtype=wp.int32), inv_h2: wp.vec3,
                     omega: float, iterations: int):
    """`iterations` red-black SOR sweeps of L p = b for world wp.tid() (launch over nworld, CPU), in the
    colour-split scratch of sor_scratch() that sor_split_static filled; arrays contiguous."""
    _solve_world(p, b, mask, split, split_mask, inv_h2, omega, iterations, wp.tid())


@wp.func_native(_GRADIENT)
def _gradient_world(u: wp.array4d(dtype=wp.vec3), p: wp.array4d(dtype=float), mask: wp.array4d(dtype=wp.int32),
                    inv_h: wp.vec3, w: int):
    ...


@wp.kernel
def subtract_gradient_planes(u: wp.array4d(dtype=wp.vec3), p: wp.array4d(dtype=float),
                             mask: wp.array4d(dtype=wp.int32), inv_h: wp.vec3):
    """u <- u - A G p in world wp.tid() (launch over nworld, CPU); cells with mask 0 keep u."""
    _gradient_world(u, p, mask, inv_h, wp.tid())


def sor_scratch(nworld: int, grid: tuple, device: str) -> tuple:
    """The colour-split scratch of sor_solve_planes: p, b and 1/diag of both colours (float) and the
    face mask of both (int32), each colour nx ny ceil(nz / 2) cells between two guards, zeroed."""
    part = split_part(*grid)
    return (wp.zeros((nworld, 6 * part), dtype=float, device=device),
            wp.zeros((nworld, 2 * part), dtype=wp.int32, device=device))
