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

wp.set_module_options({"enable_backward": False, "optimization_level": 3})

_W1 = r"""
#pragma clang fp contract(off)
const long D = z.shape[0], n = z.shape[1], L = z.shape[2];
double* buf = scratch.data;
// numpy's pairwise summation (numpy/_core/src/umath/loops_utils.h.src, PW_BLOCKSIZE 128)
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
for (long w = 0; w < n; ++w) {
  const double* s = weights.data + w * L;
  double total = 0.0;
  for (long d = 0; d < D; ++d) {
    const double* x = z.data + (d * n + w) * L;
    const wp::int64* o = order.data + (d * n + w) * L;
    double cdf = s[o[0]], prev = x[o[0]];
    for (long i = 0; i + 1 < L; ++i) {
      const double next = x[o[i + 1]];
      buf[i] = __builtin_fabs(cdf) * (next - prev);   // |F_a - F_b| (z_{i+1} - z_i)
      prev = next;
      cdf = cdf + s[o[i + 1]];
    }
    total = total + pairwise(pairwise, buf, L - 1);
  }
  out.data[w] = total;
}
"""


@wp.func_native(_W1)
def _w1(z: wp.array3d(dtype=wp.float64), weights: wp.array2d(dtype=wp.float64),
        order: wp.array3d(dtype=wp.int64), scratch: wp.array(dtype=wp.float64), out: wp.array(dtype=wp.float64)):
    ...


@wp.kernel
def _w1_kernel(z: wp.array3d(dtype=wp.float64), weights: wp.array2d(dtype=wp.float64),
               order: wp.array3d(dtype=wp.int64), scratch: wp.array(dtype=wp.float64),
               out: wp.array(dtype=wp.float64)):
    _w1(z, weights, order, scratch, out)


def sorted_w1_sum(z: np.ndarray, signed: np.ndarray, order: np.ndarray) -> np.ndarray:
    """Sum over d of the W1 over the support z[d] in the sort order order[d]: z (D, W, L) float64,
    signed (W, L) float64 (normalised weights of a minus those of b), order (D, W, L) the sort of each
    z[d] along its last axis -> (W,) float64, numpy's numbers for ((0 + W1_0) + W1_1) + ... with
    W1_d = np.sum(np.abs(np.cumsum(signed[order[d]])[:-1]) * np.diff(z[d][order[d]]))."""
    z = np.ascontiguousarray(z, dtype=np.float64)
    signed = np.ascontiguousarray(signed, dtype=np.float64)
    order = np.ascontiguousarray(order, dtype=np.int64)
    D, W, L = z.shape
    if signed.shape != (W, L) or order.shape != z.shape or L < 1:
        raise ValueError(f"z {z.shape}, signed {signed.shape} and order {order.shape} must be (D, W, L), "
                         f"(W, L) and (D, W, L) with L >= 1")
    out = np.empty(W)
    scratch = np.empty(max(L - 1, 1))
    arrays = [wp.array(a, dtype=wp.float64 if a.dtype == np.float64 else wp.int64, device="cpu", copy=False)
              for a in (z, signed, order, scratch, out)]
    wp.launch(_w1_kernel, dim=1, inputs=arrays, device="cpu")
    return out
