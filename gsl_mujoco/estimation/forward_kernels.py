"""Warp kernels of the estimators' forward model C(r; theta) (forward.py's module doc has the model).

One thread per (world, hypothesis[, point]) evaluates the closed form in float32, so the model costs
no temporaries and runs on the CPU or, next to the plume, on a GPU:

``predict``      C (W,H,P) for H hypotheses at P points per world (the PF, KL, Gramians, planner).
``correlation``  the score of Eq. (proj_mle) for H hypotheses against a window of N samples per world,
                 fusing the model with the three sums Y.a, 1.a and a.a (no (W,H,N) array at all);
                 a block of threads shares a hypothesis's samples (launch_tiled, score_lanes).
``predict_into``, ``cached_correlation``  the same for a device-resident cache of predictions (the
                 MLE's coarse grid): one column per new sample, and the scores from the cache.
"""
from __future__ import annotations

import math

import warp as wp

from ..warp_util import block_lanes

wp.set_module_options({"enable_backward": False, "optimization_level": 3})

# Lanes (threads of a block) that share one hypothesis's window in the scores of Eq. (proj_mle) on a
# card (ours: one warp; a window of 200 samples is then ~7 samples a lane, where one thread summing
# them all made a small search wait for its longest thread). The CPU runs one lane (score_lanes).
SCORE_LANES = 32


def score_lanes(device) -> int:
    """The block_dim of the score and ranking kernels on `device` (SCORE_LANES on a card)."""
    return block_lanes(device, SCORE_LANES)

# Abramowitz & Stegun 7.1.26, as forward.erf (absolute error < 1.5e-7).
_P = wp.constant(0.3275911)
_A0 = wp.constant(0.254829592)
_A1 = wp.constant(-0.284496736)
_A2 = wp.constant(1.421413741)
_A3 = wp.constant(-1.453152027)
_A4 = wp.constant(1.061405429)
_HALF_SQRT_PI = wp.constant(0.5 * math.sqrt(math.pi))
_TWO_PI_POW_1_5 = wp.constant((2.0 * math.pi) ** 1.5)
# A term whose Gaussian factor exp(-E_min) is below e^-40 is 0 (ours: < 1e-19 kg/m^3 with the
# default release, 15 orders below the sensor noise); its erf terms are then not evaluated.
_E_CUTOFF = wp.constant(40.0)


@wp.struct
class PlumeParams:
    """The model's constants (ForwardModel's attributes): emission rate q [kg/s], initial variance
    var0 [m^2], variance growth per axis var_rate [m^2/s], buoyancy a_b [m/s^2] and its decay c_b [1/s],
    oldest puff age max_age [s], wind floor min_speed [m/s]."""

    q: float
    var0: float
    var_rate: wp.vec3
    a_b: float
    c_b: float
    max_age: float
    min_speed: float


@wp.func
def erf_as(x: float) -> float:
    """erf(x) by A&S 7.1.26; +-1 from |x| = 4 on, where 1 - erfc(x) rounds to 1 in float32 anyway."""
    ax = wp.abs(x)
    if ax >= 4.0:
        return wp.where(x < 0.0, -1.0, 1.0)
    t = 1.0 / (1.0 + _P * ax)
    poly = t * (_A0 + t * (_A1 + t * (_A2 + t * (_A3 + t * _A4))))
    v = 1.0 - poly * wp.exp(-ax * ax)
    return wp.where(x < 0.0, -v, v)


@wp.func
def floor_speed(u: wp.vec3, vmin: float) -> wp.vec3:
    """|u| raised to vmin, keeping the direction (+x for an exact zero)."""
    speed = wp.length(u)
    out = u
    if speed < vmin:
        if speed > 0.0:
            out = u * (vmin / speed)
        else:
            out = wp.vec3(vmin, 0.0, 0.0)
    return out


@wp.func
def age_integral(bb: float, bv: float, inv_vv: float, inv_width: float, a0: float, max_age: float) -> float:
    """int_0^A exp(-E) da, E = (bb - 2 bv s + vv s^2) / 2, s = a - a0: an exact Gaussian in s
    (inv_vv = 1 / vv, inv_width = sqrt(vv / 2), shared by the real and the image puff), divided by
    the width sqrt(2 / vv)."""
    s_star = bv * inv_vv
    e_min = 0.5 * wp.max(bb - bv * s_star, 0.0)
    if e_min > _E_CUTOFF:
        return 0.0
    lo = (-a0 - s_star) * inv_width
    hi = (max_age - a0 - s_star) * inv_width
    return wp.exp(-e_min) * (erf_as(hi) - erf_as(lo))


@wp.func
def concentration(r: wp.vec3, u_raw: wp.vec3, theta: wp.vec3, m: PlumeParams) -> float:
    """Mean concentration at r of a release at theta in wind u_raw: Eq. (puff_conc_final) integrated over
    release times (forward.py's module doc); the image puff at -z gives the ground reflection."""
    u = floor_speed(u_raw, m.min_speed)
    d = r - theta
    a0 = wp.clamp(wp.dot(d, u) / wp.dot(u, u), 0.0, m.max_age)
    ix = 1.0 / (m.var0 + m.var_rate[0] * a0)                 # 1 / sigma^2 per axis at age a0
    iy = 1.0 / (m.var0 + m.var_rate[1] * a0)
    iz = 1.0 / (m.var0 + m.var_rate[2] * a0)
    decay = wp.exp(-m.c_b * a0)
    rise = m.a_b * a0
    if m.c_b > 0.0:
        rise = (m.a_b / m.c_b) * (1.0 - decay)
    wz = u[2] + m.a_b * decay                                 # vertical speed of the centre at a0
    ex = d[0] - u[0] * a0                                     # horizontal residuals about x(a0)
    ey = d[1] - u[1] * a0
    bb = ex * ex * ix + ey * ey * iy
    bv = ex * u[0] * ix + ey * u[1] * iy
    vv = wp.max(u[0] * u[0] * ix + u[1] * u[1] * iy + wz * wz * iz, 1.0e-12)
    inv_vv = 1.0 / vv
    inv_width = wp.sqrt(0.5 * vv)
    ez = d[2] - u[2] * a0 - rise                              # real puff, centre rising at +wz
    ei = r[2] + theta[2] + u[2] * a0 + rise                   # image puff at -z, moving at -wz
    real = age_integral(bb + ez * ez * iz, bv + ez * wz * iz, inv_vv, inv_width, a0, m.max_age)
    image = age_integral(bb + ei * ei * iz, bv - ei * wz * iz, inv_vv, inv_width, a0, m.max_age)
    width = wp.sqrt(2.0 * inv_vv)
    return m.q / _TWO_PI_POW_1_5 * wp.sqrt(ix * iy * iz) * _HALF_SQRT_PI * width * (real + image)


@wp.kernel
def predict(points: wp.array2d(dtype=wp.vec3d), wind: wp.array2d(dtype=wp.vec3d),
            hypotheses: wp.array2d(dtype=wp.vec3d), m: PlumeParams, out: wp.array3d(dtype=wp.float64)):
    """out[w, h, p] = C(points[w, p]; hypotheses[w, h]) in wind[w, p], from the float64 inputs rounded
    to float32 (as torch's .to(float32) rounds them)."""
    w, h, p = wp.tid()
    out[w, h, p] = wp.float64(concentration(wp.vec3(points[w, p]), wp.vec3(wind[w, p]), wp.vec3(hypotheses[w, h]), m))


@wp.kernel
def predict_into(samples: wp.array2d(dtype=wp.float64), hypotheses: wp.array(dtype=wp.vec3), m: PlumeParams,
                 cache: wp.array3d(dtype=float)):
    """cache[row, h, slot] = C(r; hypotheses[h]) in wind u of each new sample samples[i] = (row, slot,
    y, r, u) (DeviceWindow.write's rows; r and u rounded to float32): one new sample's column of a
    cache of predictions (the MLE's coarse grid, one slot per window sample)."""
    i, h = wp.tid()
    r = wp.vec3(float(samples[i, 3]), float(samples[i, 4]), float(samples[i, 5]))
    u = wp.vec3(float(samples[i, 6]), float(samples[i, 7]), float(samples[i, 8]))
    cache[int(samples[i, 0]), h, int(samples[i, 1])] = concentration(r, u, hypotheses[h], m)


@wp.func
def add_sample(sums: wp.vec4d, yc: float, a: float) -> wp.vec4d:
    """The sums (yc.a, 1.a, a.a, n) of Eq. (proj_mle), in float64, with one more sample."""
    return sums + wp.vec4d(wp.float64(yc * a), wp.float64(a), wp.float64(a * a), wp.float64(1.0))


@wp.func
def projected_score(sums: wp.vec4d, eps: float, nonnegative: int) -> wp.float64:
    """Eq. (proj_mle) from the sums (yc.a, 1.a, a.a, n) (0 for n = 0, and for yc.a <= 0 when
    nonnegative)."""
    num = sums[0]
    s = wp.float64(0.0)
    if sums[3] > wp.float64(0.0):
        e = wp.float64(eps)
        den = wp.max(sums[2] - sums[1] * sums[1] / sums[3] + e, e)
        s = num * num / den
        if nonnegative != 0 and num <= wp.float64(0.0):
            s = wp.float64(0.0)
    return s


@wp.kernel
def cached_correlation(cache: wp.array3d(dtype=float), rows: wp.array(dtype=int),
                       window: wp.array3d(dtype=float), eps: float, nonnegative: int,
                       score: wp.array2d(dtype=wp.float64)):
    """Eq. (proj_mle) of the cached predictions cache[rows[i], h, :] against window i (as in
    correlation, slot j of the window is slot j of the cache)."""
    i, h = wp.tid()
    w = rows[i]
    sums = wp.vec4d()
    for j in range(window.shape[1]):
        if window[i, j, 1] > 0.0:
            sums = add_sample(sums, window[i, j, 0], cache[w, h, j])
    score[i, h] = projected_score(sums, eps, nonnegative)


@wp.func
def window_score(window: wp.array3d(dtype=float), w: int, theta: wp.vec3, eps: float, nonnegative: int,
                 m: PlumeParams, lane: int) -> wp.float64:
    """Eq. (proj_mle) of the hypothesis theta against window w: (yc.a)^2 / (a.a - (1.a)^2 / n + eps) over
    the n window samples of weight 1; sums in float64. window[w, j] = (yc, weight, r, u): the centred
    observation (0 where weight 0), the weight (0 or 1), the sample's position and wind. A block of
    lanes shares the hypothesis (launch_tiled with score_lanes): lane k sums the samples k, k + lanes,
    ... and the block adds the lanes' sums; every lane of the block must call it, and each gets the
    score."""
    sums = wp.vec4d()
    for j in range(lane, window.shape[1], wp.block_dim()):
        if window[w, j, 1] > 0.0:
            r = wp.vec3(window[w, j, 2], window[w, j, 3], window[w, j, 4])
            u = wp.vec3(window[w, j, 5], window[w, j, 6], window[w, j, 7])
            sums = add_sample(sums, window[w, j, 0], concentration(r, u, theta, m))
    total = wp.tile_sum(wp.tile(sums), axis=1)
    return projected_score(wp.vec4d(total[0], total[1], total[2], total[3]), eps, nonnegative)


@wp.kernel
def correlation(window: wp.array3d(dtype=float), hypotheses: wp.array3d(dtype=float), eps: float,
                nonnegative: int, m: PlumeParams, score: wp.array2d(dtype=wp.float64)):
    """window_score of hypothesis h of world w, a block of lanes each (launch_tiled over (W, H));
    hypotheses[w, h] = (theta, todo): hypotheses with todo 0 score 0 without being evaluated."""
    w, h, lane = wp.tid()
    if hypotheses[w, h, 3] == 0.0:
        score[w, h] = wp.float64(0.0)
        return
    theta = wp.vec3(hypotheses[w, h, 0], hypotheses[w, h, 1], hypotheses[w, h, 2])
    value = window_score(window, w, theta, eps, nonnegative, m, lane)
    if lane == 0:
        score[w, h] = value
