"""The safety filter's per-step pass over all worlds as one native C++ loop (Warp's func_native on the
CPU): the barriers h, their gradients and valid mask (barriers.barrier_values), the QP's barrier
lower bounds (rcbf.barrier_lower_bounds), the fast-path test of RCBF.filter (x = 0 feasible), the
smallest obstacle and band barriers, and the checks of the obstacle slots below counts
(barriers.check_obstacle_values; counts must lie in [0, K]). The same float64 operations in the same order as the numpy
formulas, without contractions, so the values are bit-identical (tests/test_rcbf.py).

Why native: numpy makes ~40 passes over the (W, M) and (W, M, 3) arrays, each a few cells wide, and
fancy-indexes the used slots to check them; at 8 192 drones that took 23 ms a step on this project's
2-core CPU and 19 ms on an H100 machine's host (docs/ROOFLINE.md section 22).
"""
from __future__ import annotations

import numpy as np
import warp as wp

from ..config import RCBFConfig
from ..warp_launch import launch

wp.set_module_options({"enable_backward": False, "optimization_level": 3})

# One world w: the K obstacle slots, then the planes (floor, ceiling, the walls when there), as in
# barriers.barrier_values; lower = -gamma_b h_eff + |grad| d_max - grad . u where valid, else -inf;
# flags bit 0: a non-finite value in a used slot, bit 1: a radius <= 0 (counts are in [0, K]).
_PASS = r"""
#pragma clang fp contract(off)
const int W = r.shape[0], K = obstacles.shape[1], M = h.shape[1];
const double* q = constants.data;                      // filter_pass's CONSTANTS, in order
const double z_min = q[0], z_max = q[1], lx = q[2], ly = q[3], delta_s = q[4], band_margin = q[5],
             gamma_b = q[6], d_max = q[7], v_max = q[8];
const bool speed_box = q[9] != 0.0;
const double inf = __builtin_inf(), tiny = 1e-12;
for (int w = 0; w < W; ++w) {
  const double* rw = r.data + 3 * w;
  const double* uw = u_blend.data + 3 * w;
  const double* ow = obstacles.data + 4 * (long)w * K;
  double* hw = h.data + (long)w * M;
  double* gw = grad.data + 3 * (long)w * M;
  double* lw = lower.data + (long)w * M;
  wp::uint8* vw = valid.data + (long)w * M;
  const long n = counts.data[w];
  int bad = 0;
  for (int k = 0; k < K; ++k) {
    const bool used = k < n;
    const double* c = ow + 4 * k;
    if (used) {
      if (!(__builtin_isfinite(c[0]) && __builtin_isfinite(c[1]) && __builtin_isfinite(c[2]) && __builtin_isfinite(c[3])))
        bad |= 1;
      if (c[3] <= 0.0) bad |= 2;
    }
    const double d0 = rw[0] - (used ? c[0] : 0.0), d1 = rw[1] - (used ? c[1] : 0.0), d2 = rw[2] - (used ? c[2] : 0.0);
    const double dist = __builtin_sqrt((d0 * d0 + d1 * d1) + d2 * d2);
    const double safe = dist > tiny ? dist : tiny;
    double* g = gw + 3 * k;
    if (!used) { g[0] = 0.0; g[1] = 0.0; g[2] = 0.0; }
    else if (dist > tiny) { g[0] = d0 / safe; g[1] = d1 / safe; g[2] = d2 / safe; }
    else { g[0] = 0.0; g[1] = 0.0; g[2] = 1.0; }
    hw[k] = used ? dist - c[3] : inf;
    vw[k] = used ? 1 : 0;
  }
  for (int j = K; j < M; ++j) {
    double* g = gw + 3 * j;
    g[0] = 0.0; g[1] = 0.0; g[2] = 0.0;
    vw[j] = 1;
  }
  hw[K] = +1.0 * (rw[2] - z_min); gw[3 * K + 2] = +1.0;
  hw[K + 1] = -1.0 * (rw[2] - z_max); gw[3 * (K + 1) + 2] = -1.0;
  if (M > K + 2) {
    hw[K + 2] = +1.0 * (rw[0] - 0.0); gw[3 * (K + 2)] = +1.0;
    hw[K + 3] = -1.0 * (rw[0] - lx); gw[3 * (K + 3)] = -1.0;
    hw[K + 4] = +1.0 * (rw[1] - 0.0); gw[3 * (K + 4) + 1] = +1.0;
    hw[K + 5] = -1.0 * (rw[1] - ly); gw[3 * (K + 5) + 1] = -1.0;
  }
  bool out = false;
  double min_obstacle = inf, min_plane = inf;
  for (int j = 0; j < M; ++j) {
    const double* g = gw + 3 * j;
    const double h_eff = hw[j] - (j < K ? delta_s : band_margin);
    const double rhs = -gamma_b * h_eff + __builtin_sqrt((g[0] * g[0] + g[1] * g[1]) + g[2] * g[2]) * d_max;
    const double lo = vw[j] ? rhs - ((g[0] * uw[0] + g[1] * uw[1]) + g[2] * uw[2]) : -inf;
    lw[j] = lo;
    out = out || lo > 0.0;
    if (j < K) min_obstacle = hw[j] < min_obstacle ? hw[j] : min_obstacle;
    else min_plane = hw[j] < min_plane ? hw[j] : min_plane;
  }
  if (speed_box)
    for (int a = 0; a < 3; ++a) out = out || __builtin_fabs(uw[a]) > v_max;
  outside.data[w] = out ? 1 : 0;
  min_barrier.data[w] = min_obstacle;
  min_band.data[w] = min_plane;
  flags.data[w] = bad;
}
"""


@wp.func_native(_PASS)
def _pass(r: wp.array2d(dtype=wp.float64), u_blend: wp.array2d(dtype=wp.float64), obstacles: wp.array3d(dtype=wp.float64),
          counts: wp.array(dtype=wp.int64), constants: wp.array(dtype=wp.float64), h: wp.array2d(dtype=wp.float64),
          grad: wp.array3d(dtype=wp.float64), valid: wp.array2d(dtype=wp.uint8), lower: wp.array2d(dtype=wp.float64),
          outside: wp.array(dtype=wp.uint8), min_barrier: wp.array(dtype=wp.float64),
          min_band: wp.array(dtype=wp.float64), flags: wp.array(dtype=wp.int32)):
    ...


@wp.kernel
def _pass_kernel(r: wp.array2d(dtype=wp.float64), u_blend: wp.array2d(dtype=wp.float64),
                 obstacles: wp.array3d(dtype=wp.float64), counts: wp.array(dtype=wp.int64),
                 constants: wp.array(dtype=wp.float64), h: wp.array2d(dtype=wp.float64),
                 grad: wp.array3d(dtype=wp.float64), valid: wp.array2d(dtype=wp.uint8),
                 lower: wp.array2d(dtype=wp.float64), outside: wp.array(dtype=wp.uint8),
                 min_barrier: wp.array(dtype=wp.float64), min_band: wp.array(dtype=wp.float64),
                 flags: wp.array(dtype=wp.int32)):
    _pass(r, u_blend, obstacles, counts, constants, h, grad, valid, lower, outside, min_barrier, min_band, flags)


# The RCBFConfig fields the pass reads, in the order of _PASS's q[].
CONSTANTS = ("z_min", "z_max", "lx", "ly", "delta_s", "band_margin", "gamma_b", "d_max", "v_max", "speed_box")


def filter_pass(r: np.ndarray, u_blend: np.ndarray, obstacles: np.ndarray, counts: np.ndarray,
                num_barriers: int, cfg: RCBFConfig) -> dict:
    """The filter's pass over W worlds: r, u_blend (W,3) float64, obstacles (W,K,4) float64, counts (W,)
    int64 in [0, K], all C-contiguous, M = num_barriers. Returns h, lower (W,M), grad (W,M,3), valid (W,M) bool,
    outside (W,) bool (x = 0 infeasible: the world needs the solver), min_barrier, min_band (W,) and
    flags (W,) int (nonzero: a slot below counts fails barriers.check_obstacle_values)."""
    w = r.shape[0]
    out = {"h": np.empty((w, num_barriers)), "grad": np.empty((w, num_barriers, 3)),
           "valid": np.empty((w, num_barriers), dtype=np.uint8), "lower": np.empty((w, num_barriers)),
           "outside": np.empty(w, dtype=np.uint8), "min_barrier": np.empty(w), "min_band": np.empty(w),
           "flags": np.empty(w, dtype=np.int32)}
    lx, ly = cfg.domain_xy
    fields = {"lx": lx, "ly": ly}
    constants = np.array([float(fields[n] if n in fields else getattr(cfg, n)) for n in CONSTANTS])
    launch(_pass_kernel, 1, [r, u_blend, obstacles, counts, constants, out["h"], out["grad"], out["valid"], out["lower"],
                             out["outside"], out["min_barrier"], out["min_band"], out["flags"]], "cpu")
    out["valid"] = out["valid"].view(bool)
    out["outside"] = out["outside"].view(bool)
    return out
