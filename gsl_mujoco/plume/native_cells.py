"""The C++ of one cell of the fluid step's pointwise operators (wind.py steps 1, 3 and 4), shared by
the two launch layouts: the CPU layout's native loops over a world (advection_cpu.py, forcing_cpu.py,
projection_cpu.py) and the GPU layout's kernels, a thread per cell (wind_kernels.step_kernels, through
the per-cell functions below). Both thus make the same float32 operations in the same order, and
their fields are bit-identical (tests/test_wind.py).

Each operator is a macro of a cell's flat index within its world and, where it reads neighbours, of
theirs (clamped to the grid); it reads the world's pointers and the constants its setup string names.
The GPU functions take the grid's sizes as arguments, which the kernels pass as compile-time
constants, so that after inlining their offsets fold to 32-bit constants: Warp's array indexing spent
a 64-bit multiply and a wrap of negative indices on each index (bench/kernel_instructions.py,
docs/ROOFLINE.md section 22).
"""
from __future__ import annotations

import warp as wp

wp.set_module_options({"enable_backward": False, "optimization_level": 3})

# The decoding of a face-mask bit (wind_kernels' doc) as the float the weights multiply by.
BIT = "#define BIT(M, D) ((float)(((M) >> (D)) & 1))\n"

# b = D u (wind_kernels.divergence_at): per axis the FLUID face means and the OPEN faces' own values.
# Reads U (u), M (the face mask), hx, hy, hz (1/h); writes D.
DIV_CELL = r"""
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
"""

# v = u - A G p (wind_kernels.cell_grad): per axis the mean of the two face gradients. Reads U (u),
# P (p), M, hx, hy, hz (1/h); writes V (v = u where the mask is 0), which may be U.
GRAD_CELL = r"""
#define GRAD_CELL(C, XM, XP, YM, YP, ZM, ZP) { \
  const int m = M[C]; const float pc = P[C]; const float* uc = U + 3 * (C); float* vc = V + 3 * (C); \
  const float sx = (BIT(m, 0) - BIT(m, 1)) + 2.0f * (BIT(m, 8) - BIT(m, 9)); \
  const float sy = (BIT(m, 2) - BIT(m, 3)) + 2.0f * (BIT(m, 10) - BIT(m, 11)); \
  const float sz = (BIT(m, 4) - BIT(m, 5)) + 2.0f * (BIT(m, 12) - BIT(m, 13)); \
  const float gx = (BIT(m, 1) * P[XP] - BIT(m, 0) * P[XM]) + sx * pc; \
  const float gy = (BIT(m, 3) * P[YP] - BIT(m, 2) * P[YM]) + sy * pc; \
  const float gz = (BIT(m, 5) * P[ZP] - BIT(m, 4) * P[ZM]) + sz * pc; \
  const float ux = uc[0] - 0.5f * (hx * gx), uy = uc[1] - 0.5f * (hy * gy), uz = uc[2] - 0.5f * (hz * gz); \
  vc[0] = m != 0 ? ux : uc[0]; vc[1] = m != 0 ? uy : uc[1]; vc[2] = m != 0 ? uz : uc[2]; }
"""

# Semi-Lagrangian advection of the cell C at (i, j, k) (wind_kernels' advect with grid.sample_vec3):
# out = u(x - dt u*), u* = u(x) (Euler, rk2 = 0) or u(x - dt/2 u(x)) (RK2), trilinear sampling clamped
# to the grid, 0 in obstacles (every cell is computed, so that the CPU's loop has no branch). Reads U,
# S (solid), nx, ny, nz, row, plane, hx, hy, hz (h), dt, rk2; writes O.
ADVECT_CELL = r"""
#define SAMPLE(PX, PY, PZ, V0, V1, V2) { \
  const float x_ = wp::clamp((PX) / hx - 0.5f, 0.0f, (float)(nx - 1)); \
  const float y_ = wp::clamp((PY) / hy - 0.5f, 0.0f, (float)(ny - 1)); \
  const float z_ = wp::clamp((PZ) / hz - 0.5f, 0.0f, (float)(nz - 1)); \
  int i0 = (int)wp::floor(x_); i0 = i0 < nx - 2 ? i0 : nx - 2; \
  int j0 = (int)wp::floor(y_); j0 = j0 < ny - 2 ? j0 : ny - 2; \
  int k0 = (int)wp::floor(z_); k0 = k0 < nz - 2 ? k0 : nz - 2; \
  const float fx = x_ - (float)i0, fy = y_ - (float)j0, fz = z_ - (float)k0; \
  const float* q = U + 3 * (i0 * plane + j0 * row + k0); \
  const int di = 3 * plane, dj = 3 * row, dk = 3; \
  float v_[3]; \
  for (int a = 0; a < 3; ++a) { \
    const float c00 = q[a] * (1.0f - fx) + q[di + a] * fx; \
    const float c10 = q[dj + a] * (1.0f - fx) + q[di + dj + a] * fx; \
    const float c01 = q[dk + a] * (1.0f - fx) + q[di + dk + a] * fx; \
    const float c11 = q[dj + dk + a] * (1.0f - fx) + q[di + dj + dk + a] * fx; \
    const float e0 = c00 * (1.0f - fy) + c10 * fy; \
    const float e1 = c01 * (1.0f - fy) + c11 * fy; \
    v_[a] = e0 * (1.0f - fz) + e1 * fz; } \
  V0 = v_[0]; V1 = v_[1]; V2 = v_[2]; }
#define ADVECTED(C, I, J, K) \
  const float x = ((float)(I) + 0.5f) * hx, y = ((float)(J) + 0.5f) * hy, z = ((float)(K) + 0.5f) * hz; \
  float b0 = U[3 * (C)], b1 = U[3 * (C) + 1], b2 = U[3 * (C) + 2]; \
  if (rk2 != 0) { const float half = 0.5f * dt; SAMPLE(x - half * b0, y - half * b1, z - half * b2, b0, b1, b2) } \
  float v0, v1, v2; \
  SAMPLE(x - dt * b0, y - dt * b1, z - dt * b2, v0, v1, v2) \
  const bool fluid = S[C] == 0;
#define ADVECT_CELL(C, I, J, K) { ADVECTED(C, I, J, K) \
  O[3 * (C)] = fluid ? v0 : 0.0f; O[3 * (C) + 1] = fluid ? v1 : 0.0f; O[3 * (C) + 2] = fluid ? v2 : 0.0f; }
"""

# The forcing of the cell C at level K (wind_kernels' force): u <- keep[k] (u + relax (shear[k] m - u)),
# 0 in obstacles. Reads U, S, sh (shear), kp (keep), m0, m1, m2 (the OU mean), relax; writes O (which
# may alias U: the cell is read before it is written). STORE_FORCED stores the forced (v0, v1, v2).
FORCE_CELL = r"""
#define STORE_FORCED(C, K) \
  O[3 * (C)] = fluid ? kp[K] * (v0 + relax * (sh[K] * m0 - v0)) : 0.0f; \
  O[3 * (C) + 1] = fluid ? kp[K] * (v1 + relax * (sh[K] * m1 - v1)) : 0.0f; \
  O[3 * (C) + 2] = fluid ? kp[K] * (v2 + relax * (sh[K] * m2 - v2)) : 0.0f;
#define FORCE_CELL(C, K) { \
  const bool fluid = S[C] == 0; \
  const float v0 = U[3 * (C)], v1 = U[3 * (C) + 1], v2 = U[3 * (C) + 2]; \
  STORE_FORCED(C, K) }
"""

# The pointers of world w that ADVECT_CELL and FORCE_CELL read and write (u, solid, out), and the
# constants of each: 1 / h ... h, and the forcing's OU mean, shear and drag factors.
FIELD_POINTERS = r"""
const float* U = (const float*)u.data + 3 * w * world;
const int* S = solid.data + w * world;
float* O = (float*)out.data + 3 * w * world;
"""
ADVECT_CONSTANTS = r"""
const float hx = h[0], hy = h[1], hz = h[2];
"""
FORCE_CONSTANTS = r"""
const float m0 = mean.data[w][0], m1 = mean.data[w][1], m2 = mean.data[w][2];
const float* sh = shear.data;
const float* kp = keep.data;
"""

# A GPU thread's cell: its flat index C in world w and those of its six neighbours (clamped).
_CELL_AT = r"""
const int row = nz, plane = ny * nz;
const long world = (long)nx * plane;
const int C = i * plane + j * row + k;
const int XM = C - (i > 0 ? plane : 0), XP = C + (i < nx - 1 ? plane : 0);
const int YM = C - (j > 0 ? row : 0), YP = C + (j < ny - 1 ? row : 0);
const int ZM = C - (k > 0 ? 1 : 0), ZP = C + (k < nz - 1 ? 1 : 0);
"""


@wp.func_native(_CELL_AT + BIT + DIV_CELL + r"""
const float hx = inv_h[0], hy = inv_h[1], hz = inv_h[2];
const float* U = (const float*)u.data + 3 * w * world;
const int* M = mask.data + w * world;
float* D = div.data + w * world;
DIV_CELL(C, XM, XP, YM, YP, ZM, ZP)
#undef DIV_CELL
#undef BIT
""")
def divergence_cell(u: wp.array4d(dtype=wp.vec3), mask: wp.array4d(dtype=wp.int32), inv_h: wp.vec3,
                    div: wp.array4d(dtype=float), w: int, i: int, j: int, k: int, nx: int, ny: int, nz: int):
    """b = D u of cell (i, j, k) of world w (DIV_CELL); arrays contiguous."""
    ...


@wp.func_native(_CELL_AT + BIT + GRAD_CELL + r"""
const float hx = inv_h[0], hy = inv_h[1], hz = inv_h[2];
const float* U = (const float*)u.data + 3 * w * world;
const float* P = p.data + w * world;
const int* M = mask.data + w * world;
float* V = (float*)out.data + 3 * w * world;
GRAD_CELL(C, XM, XP, YM, YP, ZM, ZP)
#undef GRAD_CELL
#undef BIT
""")
def subtract_gradient_cell(u: wp.array4d(dtype=wp.vec3), p: wp.array4d(dtype=float), mask: wp.array4d(dtype=wp.int32),
                           inv_h: wp.vec3, out: wp.array4d(dtype=wp.vec3), w: int, i: int, j: int, k: int, nx: int,
                           ny: int, nz: int):
    """out = u - A G p at cell (i, j, k) of world w (GRAD_CELL); out may be u; arrays contiguous."""
    ...


@wp.func_native(_CELL_AT + ADVECT_CELL + FIELD_POINTERS + ADVECT_CONSTANTS + r"""
ADVECT_CELL(C, i, j, k)
#undef ADVECT_CELL
#undef ADVECTED
#undef SAMPLE
""")
def advect_cell(u: wp.array4d(dtype=wp.vec3), solid: wp.array4d(dtype=wp.int32), h: wp.vec3, dt: float, rk2: int,
                out: wp.array4d(dtype=wp.vec3), w: int, i: int, j: int, k: int, nx: int, ny: int, nz: int):
    """The advected velocity of cell (i, j, k) of world w into out (ADVECT_CELL); arrays contiguous."""
    ...


@wp.func_native(_CELL_AT + FORCE_CELL + FIELD_POINTERS + FORCE_CONSTANTS + r"""
FORCE_CELL(C, k)
#undef FORCE_CELL
#undef STORE_FORCED
""")
def force_cell(u: wp.array4d(dtype=wp.vec3), mean: wp.array(dtype=wp.vec3), solid: wp.array4d(dtype=wp.int32),
               shear: wp.array(dtype=float), keep: wp.array(dtype=float), relax: float, out: wp.array4d(dtype=wp.vec3),
               w: int, i: int, j: int, k: int, nx: int, ny: int, nz: int):
    """The forced velocity of cell (i, j, k) of world w into out, which may alias u (FORCE_CELL)."""
    ...


@wp.func_native(_CELL_AT + ADVECT_CELL + FORCE_CELL + FIELD_POINTERS + ADVECT_CONSTANTS + FORCE_CONSTANTS + r"""
{ ADVECTED(C, i, j, k) STORE_FORCED(C, k) }
#undef ADVECT_CELL
#undef ADVECTED
#undef SAMPLE
#undef FORCE_CELL
#undef STORE_FORCED
""")
def advect_force_cell(u: wp.array4d(dtype=wp.vec3), solid: wp.array4d(dtype=wp.int32), h: wp.vec3, dt: float, rk2: int,
                      mean: wp.array(dtype=wp.vec3), shear: wp.array(dtype=float), keep: wp.array(dtype=float),
                      relax: float, out: wp.array4d(dtype=wp.vec3), w: int, i: int, j: int, k: int, nx: int, ny: int,
                      nz: int):
    """The advected (ADVECTED) and then forced (STORE_FORCED) velocity of cell (i, j, k) of world w into
    out, which must not be u: the two steps of a fluid step without viscosity in one pass, with the
    values of advect_cell then force_cell."""
    ...
