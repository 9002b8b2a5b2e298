"""The 1-D W1 distance of Eq. (r_emd) over a sorted support, sum_i |F_a(z_i) - F_b(z_i)| (z_{i+1} -
z_i), summed over coordinates, as one native C++ loop (Warp's func_native on the CPU): bit-identical
to its numpy formula (np.take_along_axis, np.cumsum, np.diff, np.sum), which rewards.py used before.

Per world and coordinate numpy makes five passes over the support (two gathers, the cumulative sum,
the differences, the products) and a pairwise sum; here one loop gathers, accumulates and
multiplies, and the products are summed in numpy's own pairwise order (blocks of at most 128 split
at a multiple of 8 below the half; eight interleaved partial sums in a block, combined as
((r0 + r1) + (r2 + r3)) + ((r4 + r5) + (r6 + r7)), then the rest one by one; fewer than 8 summed one
by one from 0). tests/test_rewards.py compares the two bit for bit.
"""
from __future__ import annotations

import numpy as np
import warp as wp

from .warp_launch import launch

wp.set_module_options({"enable_backward": False, "optimization_level": 3})

# numpy's pairwise summation (numpy/_core/src/umath/loops_utils.h.src, PW_BLOCKSIZE 128), then one
# world's W1 summed over the coordinates: NEXT(d, i) sets x and s to the value and signed weight of
# the i-th point of coordinate d in sorted order; the loop accumulates the CDF difference and the
# products |F_a - F_b| (z_{i+1} - z_i) in numpy's order.
_PRELUDE = r"""
#pragma clang fp contract(off)
auto pairwise = [](auto& self, const double* a, long m) -> double {
  if (m < 8) {
    double res = 0.0;
    for (long i = 0; i < m; ++i) res += a[i];
    return res;
  }
  if (m <= 128) {
    double r[8];
    for (int j = 0; j < 8; ++j) r[j] = a[j];
    long i = 8;
    for (; i < m - (m % 8); i += 8)
      for (int j = 0; j < 8; ++j) r[j] += a[i + j];
    double res = ((r[0] + r[1]) + (r[2] + r[3])) + ((r[4] + r[5]) + (r[6] + r[7]));
    for (; i < m; ++i) res += a[i];
    return res;
  }
  long m2 = m / 2;
  m2 -= m2 % 8;
  return self(self, a, m2) + self(self, a + m2, m - m2);
};
double* buf = scratch.data;
#define W1_OF_WORLD(W, D, L, NEXT) { \
  double total = 0.0; \
  for (long d = 0; d < (D); ++d) { \
    double x, s; \
    NEXT(d, 0) \
    double cdf = s, prev = x; \
    for (long i = 0; i + 1 < (L); ++i) { \
      NEXT(d, i + 1) \
      buf[i] = __builtin_fabs(cdf) * (x - prev); \
      prev = x; \
      cdf = cdf + s; \
    } \
    total = total + pairwise(pairwise, buf, (L) - 1); \
  } \
  out.data[W] = total; }
"""

# one support in a given sort order; points (W, L, D), the worlds rows[r] -> out[r]
_SORTED = _PRELUDE + r"""
const long L = z.shape[1], D = z.shape[2], n = rows.shape[0];
for (long r = 0; r < n; ++r) {
  const long w = rows.data[r];
  const double* sw = weights.data + r * L;
  const double* zw = z.data + w * L * D;
  const wp::int64* ow = order.data + w * L * D;
#define SORTED_NEXT(d, i) { const long k = ow[(i) * D + (d)]; x = zw[k * D + (d)]; s = sw[k]; }
  W1_OF_WORLD(r, D, L, SORTED_NEXT)
}
"""

# two supports a (N points) and b (M), each in its own sort order, merged as the stable argsort of
# their concatenation orders them: by value, ties a before b
_MERGED = _PRELUDE + r"""
const long N = za.shape[1], M = zb.shape[1], D = za.shape[2], L = N + M, n = rows.shape[0];
for (long r = 0; r < n; ++r) {
  const long w = rows.data[r];
  const double* sw = weights.data + r * L;
  const double *xa_w = za.data + w * N * D, *xb_w = zb.data + w * M * D;
  const wp::int64 *oa_w = oa.data + w * N * D, *ob_w = ob.data + w * M * D;
  long ia = 0, ib = 0;
#define MERGED_NEXT(d, i) { \
    if ((i) == 0) { ia = 0; ib = 0; } \
    const long ka = ia < N ? oa_w[ia * D + (d)] : 0, kb = ib < M ? ob_w[ib * D + (d)] : 0; \
    const double xa = xa_w[ka * D + (d)], xb = xb_w[kb * D + (d)]; \
    if (ib >= M || (ia < N && xa <= xb)) { x = xa; s = sw[ka]; ++ia; } \
    else { x = xb; s = sw[N + kb]; ++ib; } }
  W1_OF_WORLD(r, D, L, MERGED_NEXT)
}
"""


@wp.func_native(_SORTED)
def _w1_sorted(z: wp.array3d(dtype=wp.float64), order: wp.array3d(dtype=wp.int64), rows: wp.array(dtype=wp.int64),
               weights: wp.array2d(dtype=wp.float64), scratch: wp.array(dtype=wp.float64),
               out: wp.array(dtype=wp.float64)):
    ...


@wp.kernel
def _w1_sorted_kernel(z: wp.array3d(dtype=wp.float64), order: wp.array3d(dtype=wp.int64),
                      rows: wp.array(dtype=wp.int64), weights: wp.array2d(dtype=wp.float64),
                      scratch: wp.array(dtype=wp.float64), out: wp.array(dtype=wp.float64)):
    _w1_sorted(z, order, rows, weights, scratch, out)


@wp.func_native(_MERGED)
def _w1_merged(za: wp.array3d(dtype=wp.float64), oa: wp.array3d(dtype=wp.int64), zb: wp.array3d(dtype=wp.float64),
               ob: wp.array3d(dtype=wp.int64), rows: wp.array(dtype=wp.int64), weights: wp.array2d(dtype=wp.float64),
               scratch: wp.array(dtype=wp.float64), out: wp.array(dtype=wp.float64)):
    ...


@wp.kernel
def _w1_merged_kernel(za: wp.array3d(dtype=wp.float64), oa: wp.array3d(dtype=wp.int64),
                      zb: wp.array3d(dtype=wp.float64), ob: wp.array3d(dtype=wp.int64),
                      rows: wp.array(dtype=wp.int64), weights: wp.array2d(dtype=wp.float64),
                      scratch: wp.array(dtype=wp.float64), out: wp.array(dtype=wp.float64)):
    _w1_merged(za, oa, zb, ob, rows, weights, scratch, out)


def _launch(kernel, arrays: list, support: int) -> np.ndarray:
    """Run `kernel` on the contiguous numpy arrays (float64 or int64) plus scratch and an output of
    one value per row (arrays[-1], signed, has one row per output)."""
    out = np.empty(arrays[-1].shape[0])
    arrays = arrays + [np.empty(max(support - 1, 1)), out]
    launch(kernel, 1, arrays, "cpu")
    return out


def sorted_w1_sum(z: np.ndarray, order: np.ndarray, signed: np.ndarray, rows=None) -> np.ndarray:
    """Sum over the coordinates d of the W1 over the support z[w, :, d] in the sort order order[w, :, d],
    for the worlds w = rows[r] (all if None): z (W, L, D) float64, order (W, L, D) the stable sort of
    z along axis 1, signed (n, L) float64 (for each row, the normalised weights of a minus those of
    b) -> (n,) float64: numpy's numbers for ((0 + W1_0) + W1_1) + ... with
    W1_d = np.sum(np.abs(np.cumsum(signed[r][o])[:-1]) * np.diff(z[w, o, d])), o = order[w, :, d]."""
    z, order, signed = _contiguous(z, order, signed)
    W, L, D = z.shape
    rows = _rows(rows, W)
    if order.shape != z.shape or signed.shape != (rows.size, L) or L < 1:
        raise ValueError(f"z {z.shape}, order {order.shape} and signed {signed.shape} must be (W, L, D), "
                         f"(W, L, D) and (rows, L) with L >= 1")
    return _launch(_w1_sorted_kernel, [z, order, rows, signed], L)


def merged_w1_sum(z_a: np.ndarray, order_a: np.ndarray, z_b: np.ndarray, order_b: np.ndarray,
                  signed: np.ndarray, rows=None) -> np.ndarray:
    """sorted_w1_sum over the merged supports [z_a, z_b] (concatenated along axis 1) in their stable
    sort, without sorting them: z_a (W, N, D) and z_b (W, M, D) finite, each in its own stable sort
    order_a, order_b along axis 1; signed (n, N+M) -> (n,) float64, the same bits."""
    z_a, order_a, z_b, order_b, signed = _contiguous(z_a, order_a, z_b, order_b, signed)
    W, N, D = z_a.shape
    M = z_b.shape[1]
    rows = _rows(rows, W)
    if (order_a.shape != z_a.shape or (z_b.shape[0], z_b.shape[2]) != (W, D) or order_b.shape != z_b.shape
            or signed.shape != (rows.size, N + M)):
        raise ValueError(f"z_a {z_a.shape}, order_a {order_a.shape}, z_b {z_b.shape}, order_b {order_b.shape} "
                         f"and signed {signed.shape} must be (W, N, D), (W, N, D), (W, M, D), (W, M, D), (rows, N+M)")
    return _launch(_w1_merged_kernel, [z_a, order_a, z_b, order_b, rows, signed], N + M)


def _rows(rows, W: int) -> np.ndarray:
    rows = np.arange(W, dtype=np.int64) if rows is None else np.ascontiguousarray(rows, dtype=np.int64).reshape(-1)
    if rows.size and (rows.min() < 0 or rows.max() >= W):
        raise ValueError(f"rows {rows.tolist()} must index the {W} worlds")
    return rows


def _contiguous(*arrays) -> list:
    """C-contiguous copies (where needed): integer arrays as int64, the others as float64."""
    return [np.ascontiguousarray(a, dtype=np.int64 if np.issubdtype(np.asarray(a).dtype, np.integer) else np.float64)
            for a in arrays]
