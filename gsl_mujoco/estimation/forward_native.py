"""The numpy backend's closed form (forward.ForwardModel._plume) as one native C++ loop per pass
(Warp's func_native on the CPU), with numpy's own exp in between: bit-identical to the numpy
formulas, ~2.5x faster per (hypothesis, point) pair (~35 against ~95 ns on one core of this
project's CPU; numpy's seven exponentials are about half of what is left).

The closed form is ~100 float32 operations per pair with 7 exponentials. numpy runs each operation
as a pass over a block of pairs (about 1 ns per pair and operation, ~95 ns a pair); here the
arithmetic runs in three fused loops, and the exponentials stay numpy's (its float32 exp is its own
SIMD code, which a C library's expf does not match to the bit):

  pass 0: the along-wind travel time a0 -> the argument -c_b a0 of the rise's decay;
  np.exp;
  pass 1: everything up to the six other exponentials (the two Gaussian factors, the four erf
          terms) -> their arguments;
  np.exp;
  pass 2: the concentration.

Each pass recomputes the cheap terms before it instead of storing them. Every operation is the
one numpy makes, in numpy's order, in float32, with the scalars rounded to float32 as numpy rounds
them, and contraction to fused multiply-adds is off, so the numbers are numpy's
(tests/test_forward.py compares them bit for bit, the mission test end to end).
"""
from __future__ import annotations

import math

import numpy as np
import warp as wp

wp.set_module_options({"enable_backward": False, "optimization_level": 3})

N_EXP = 7                                          # exponentials per pair: decay, 2 Gaussians, 4 erf

# The terms of one pair (w, h, pt), e = its flat index: a0 first (TRAVEL), then the puff and its image
# up to their exponents (PUFFS); each pass is its own loop nest (_loops: no branch inside).
_TRAVEL = r"""
  const long q = w * npt + pt, e = wh * npt + pt;
  const float ux = U[q], uy = U[plane + q], uz = U[2 * plane + q];
  const float dx = R[q] - tx, dy = R[plane + q] - ty, dz = R[2 * plane + q] - tz;
  const float zsum = R[2 * plane + q] + tz;
  const float uxx = ux * ux, uyy = uy * uy;
  float a0 = (dx * ux + dy * uy + dz * uz) / (uxx + uyy + uz * uz);
  a0 = a0 < 0.0f ? 0.0f : a0;                      /* np.clip: NaN stays NaN, -0 stays -0 */
  a0 = a0 > max_age ? max_age : a0;
"""

_PUFFS = r"""
  const float vx = var0 + rx_ * a0, vy = var0 + ry_ * a0, vz = var0 + rz_ * a0;
  const float decay = X[e];
  const float rise = linear_rise ? a_b * a0 : rise_scale * (1.0f - decay);
  const float wz = uz + a_b * decay;
  const float exx = dx - ux * a0, eyy = dy - uy * a0;
  const float bb = exx * exx / vx + eyy * eyy / vy;
  const float bv = exx * ux / vx + eyy * uy / vy;
  float vv = uxx / vx + uyy / vy + wz * wz / vz;
  vv = (vv < 1e-12f) ? 1e-12f : vv;                /* np.maximum (vv >= 0 or NaN) */
  const float uz_a0 = uz * a0;
  const float ez = dz - uz_a0 - rise, ei = zsum + uz_a0 + rise;
  const float width = __builtin_sqrtf(2.0f / vv);
  const float s0 = -a0, s1 = max_age - a0;
  CLOSEST(r, bb + ez * ez / vz, bv + ez * wz / vz)      /* the real puff */
  CLOSEST(i, bb + ei * ei / vz, bv - ei * wz / vz)      /* its ground image */
"""

_HEADER = r"""
{
#pragma clang fp contract(off)
const float* __restrict__ R = r.data;              /* (3, nw, npt) points */
const float* __restrict__ U = u.data;              /* (3, nw, npt) floored winds */
const float* __restrict__ T = th.data;             /* (nw, nh, 3) hypotheses */
const float* __restrict__ P = par.data;
float* __restrict__ E = arg.data;                  /* (7, n) exponents written */
const float* __restrict__ X = ex.data;             /* (7, n) their exponentials, read */
float* __restrict__ O = out.data;                  /* (n,) concentrations */
const long n = (long)nw * nh * npt, plane = (long)nw * npt;
const float var0 = P[0], rx_ = P[1], ry_ = P[2], rz_ = P[3], a_b = P[4], neg_cb = P[5];
const float max_age = P[6], rise_scale = P[7], half_sqrt_pi = P[8], norm_q = P[9];
const float erf_p = P[10], A0 = P[11], A1 = P[12], A2 = P[13], A3 = P[14], A4 = P[15];
const bool linear_rise = P[16] != 0.0f;
/* s* = bv / vv, e_min = max(bb - bv s*, 0) / 2 and the erf arguments at the ages 0 and A */
#define CLOSEST(M, BB, BV) \
  const float bb_##M = BB, bv_##M = BV; \
  const float s_##M = bv_##M / vv; \
  const float gap_##M = bb_##M - bv_##M * s_##M; \
  const float emin_##M = 0.5f * ((gap_##M != gap_##M || gap_##M > 0.0f) ? gap_##M : 0.0f); \
  const float lo_##M = (s0 - s_##M) / width, hi_##M = (s1 - s_##M) / width;
/* forward.erf (A&S 7.1.26) of x with its exponential exp(-x^2) given */
#define ERF(x, G) __builtin_copysignf(1.0f - ERF_T(x) * (A0 + ERF_T(x) * (A1 + ERF_T(x) * (A2 + \
  ERF_T(x) * (A3 + ERF_T(x) * A4)))) * (G), x)
#define ERF_T(x) (1.0f / (1.0f + erf_p * __builtin_fabsf(x)))
#define SQ(x) (-__builtin_fabsf(x) * __builtin_fabsf(x))
"""

_EXPONENTS = r"""
  E[n + e] = -emin_r; E[2 * n + e] = -emin_i;
  E[3 * n + e] = SQ(hi_r); E[4 * n + e] = SQ(lo_r); E[5 * n + e] = SQ(hi_i); E[6 * n + e] = SQ(lo_i);
"""

_CONCENTRATION = r"""
  const float real = X[n + e] * half_sqrt_pi * width * (ERF(hi_r, X[3 * n + e]) - ERF(lo_r, X[4 * n + e]));
  const float image = X[2 * n + e] * half_sqrt_pi * width * (ERF(hi_i, X[5 * n + e]) - ERF(lo_i, X[6 * n + e]));
  O[e] = norm_q / __builtin_sqrtf(vx * vy * vz) * (real + image);
"""

_FOOTER = r"""
#undef CLOSEST
#undef ERF
#undef ERF_T
#undef SQ
}
"""


def _loops(body: str) -> str:
    """Two loop nests over the pairs (w, h, pt) around `body`, the inner loop (which vectorises)
    over the points where there are more of them than hypotheses, else over the hypotheses (the
    PF's particles and the MLE's coarse column at one point)."""
    hypothesis = "const long wh = w * nh + h; const float tx = T[3 * wh], ty = T[3 * wh + 1], tz = T[3 * wh + 2];"
    return f"""
if (npt >= nh) {{
  for (long w = 0; w < nw; ++w)
    for (long h = 0; h < nh; ++h) {{
      {hypothesis}
#pragma clang loop vectorize(enable)
      for (long pt = 0; pt < npt; ++pt) {{ {body} }}
    }}
}} else {{
  for (long w = 0; w < nw; ++w)
    for (long pt = 0; pt < npt; ++pt) {{
#pragma clang loop vectorize(enable)
      for (long h = 0; h < nh; ++h) {{ {hypothesis} {body} }}
    }}
}}"""


_PASS = (_HEADER
         + "if (stage == 0) {" + _loops(_TRAVEL + "E[e] = neg_cb * a0;") + "}\n"     # pass 0
         + "else if (stage == 1) {" + _loops(_TRAVEL + _PUFFS + _EXPONENTS) + "}\n"   # pass 1
         + "else {" + _loops(_TRAVEL + _PUFFS + _CONCENTRATION) + "}\n"             # pass 2
         + _FOOTER)


@wp.func_native(_PASS)
def _pass(r: wp.array(dtype=float), u: wp.array(dtype=float), th: wp.array(dtype=float),
          par: wp.array(dtype=float), arg: wp.array(dtype=float), ex: wp.array(dtype=float),
          out: wp.array(dtype=float), nw: int, nh: int, npt: int, stage: int):
    ...


@wp.kernel
def _pass_kernel(r: wp.array(dtype=float), u: wp.array(dtype=float), th: wp.array(dtype=float),
                 par: wp.array(dtype=float), arg: wp.array(dtype=float), ex: wp.array(dtype=float),
                 out: wp.array(dtype=float), nw: int, nh: int, npt: int, stage: int):
    _pass(r, u, th, par, arg, ex, out, nw, nh, npt, stage)


def parameters(model, erf_p: float, erf_a: tuple) -> np.ndarray:
    """The scalars of the closed form as float32, rounded as numpy rounds a Python float operand."""
    c_b = model.c_b
    values = [model.var0, *model.var_rate, model.a_b, -c_b, model.max_age,
              model.a_b / c_b if c_b > 0 else 0.0, 0.5 * math.sqrt(math.pi),
              model.q / ((2.0 * math.pi) ** 1.5), erf_p, *erf_a, 0.0 if c_b > 0 else 1.0]
    return np.asarray(values, dtype=np.float32)


class Plume:
    """forward.ForwardModel._plume's numbers by the native passes, for one model's float32
    `params` (parameters()). Its buffers (inputs, exponents, exponentials, output) are kept and
    grown as needed (fresh arrays of a block's size cost page faults on every call), and the three
    launches are recorded on them, so that a call only copies its inputs in and sets its three sizes
    (a small call costs ~3x less than three fresh launches)."""

    def __init__(self, params: np.ndarray):
        self.params = _view(params)
        self._points = self._hypotheses = self._pairs = 0            # capacities

    def __call__(self, r, u, th: np.ndarray) -> np.ndarray:
        """Points r and floored winds u, each three (W, N) float32 arrays (x, y, z), hypotheses th
        (W, H, 3) float32 -> (W, H, N) float32 (a view of the scratch output: copy it before the next
        call). The inputs are copied straight into the kept buffers, in any memory layout."""
        nw, npt = r[0].shape
        nh = th.shape[1]
        n = nw * nh * npt
        if nw * npt > self._points or nw * nh > self._hypotheses or n > self._pairs:
            self._grow(nw * npt, nw * nh, n)
        for buffer, axes in ((self._r, r), (self._u, u)):
            buffer[:3 * nw * npt].reshape(3, nw, npt)[...] = axes
        self._th[:th.size].reshape(th.shape)[...] = th
        arg, ex = (a[:N_EXP * n].reshape(N_EXP, n) for a in (self._arg, self._exp))    # (7, n)
        for stage in self._stages:
            for index, size in ((7, nw), (8, nh), (9, npt)):
                stage.set_param_at_index_from_ctype(index, size)
        with np.errstate(over="ignore", invalid="ignore"):
            self._stages[0].launch()
            np.exp(arg[0], out=ex[0])
            self._stages[1].launch()
            np.exp(arg[1:], out=ex[1:])
            self._stages[2].launch()
        return self._out[:n].reshape(nw, nh, npt)

    def _grow(self, points: int, hypotheses: int, pairs: int) -> None:
        """Buffers for at least these sizes (doubling), and the three launches recorded on them."""
        self._points, self._hypotheses, self._pairs = (max(need, 2 * have) for need, have in
                                                       ((points, self._points), (hypotheses, self._hypotheses),
                                                        (pairs, self._pairs)))
        self._r, self._u = np.zeros((2, 3 * self._points), np.float32)
        self._th = np.zeros(3 * self._hypotheses, np.float32)
        self._arg, self._exp = np.zeros((2, N_EXP * self._pairs), np.float32)
        self._out = np.zeros(self._pairs, np.float32)
        arrays = [_view(self._r), _view(self._u), _view(self._th), self.params,
                  _view(self._arg), _view(self._exp), _view(self._out)]
        self._stages = [wp.launch(_pass_kernel, dim=1, inputs=arrays + [0, 0, 0, stage], device="cpu",
                                  record_cmd=True) for stage in range(3)]


def _view(a: np.ndarray) -> wp.array:
    """A contiguous float32 numpy array as a flat Warp CPU array on the same memory."""
    return wp.array(np.ascontiguousarray(a, dtype=np.float32).reshape(-1), dtype=float, device="cpu", copy=False)
