"""The estimators' forward model C(r; theta): the puff world of Sec. II-B in the continuum limit.

A continuous release of rate Q at theta is a sum of puffs, Eq. (puff_conc_final), released at every
past time; a puff of age a sits at x(a) = theta + u a + dz(a) z_hat (uniform wind u, buoyant rise
dz(a) = (a_b / c_b)(1 - exp(-c_b a)) from Eqs. (k1, k2)) with per-axis variance

    sigma^2(a) = sigma0^2 + release_jitter^2 + 2 K_D a  (+ 2 K_D a when the Langevin noise is on),

the last term being the spread of the puff centres by the Langevin kicks of Eq. (puff_update)
(variance ell^2 a = 2 K_D a), so the model is the ensemble mean of the puff world. Its mean
concentration is

    C(r) = Q int_0^A g(r - x(a); sigma(a)) da,   g = Eq. (puff_conc_final) with the ground image,

with A the oldest puff age. The integral is evaluated in closed form per point: sigma, the rise and
the centre's velocity v = u + a_b exp(-c_b a) z_hat are frozen at the along-wind travel time
a0 = [(r - theta) . u]^+ / |u|^2, the path is linearised about x(a0), and the Gaussian in a is
integrated exactly between the ages 0 and A (two erf terms). Far downwind this is the classic
ground-reflected Gaussian plume Q / (2 pi |u| sigma_y sigma_z) exp(...) (the erf terms -> 1); near the
source and upwind it stays smooth: the erf of the release time a = 0 takes the concentration to 0
upwind over the along-wind puff size instead of a step.

Two implementations of the same closed form (ForwardConfig.backend): "numpy" (the reference, used
for the README's tables: _plume's ~100 float32 array operations per (hypothesis, point) pair, run by
native loops with numpy's exp in between, forward_native.py, to the same bits, ~35 ns a pair on
one CPU core against ~95 for the array operations) and "warp" (forward_kernels.py: one float32
thread per pair, or per hypothesis summing Eq. (proj_mle) over a window, on the CPU or next to the
plume on its GPU; a term whose Gaussian factor is below e^-40 counts 0 there without its erf
terms). They agree to ~1e-4 relative (tests/test_forward.py).

Accuracy against a dense sum of puffs (tests/test_forward.py): within 3% from ~40 m downwind; within
~20 m of the source, where the buoyant rise (4.55 m/s) curves the path, within a factor of about 2 on
the plume and lower in the crosswind tails. Per-point bins of ages with frozen sigma were tried and
cost 3-10x more for little gain near the source, so the single closed form is used.
"""
from __future__ import annotations

import contextlib
import math

import numpy as np
import torch
import warp as wp

from ..config import ConfigError, PlumeConfig
from ..config.estimation import SOURCE_Z_MAX, ForwardConfig
from ..warp_launch import launch
from ..warp_util import on_torch_stream, resolve_device, upload
from . import forward_kernels as K
from . import forward_native

__all__ = ["ForwardModel", "source_bounds", "erf"]

# Abramowitz & Stegun 7.1.26: erfc(x) = t (a1 + t (a2 + ...)) exp(-x^2), t = 1 / (1 + p x), x >= 0,
# absolute error < 1.5e-7 (numpy has no erf, and scipy is not a runtime dependency).
_P = 0.3275911
_A = (0.254829592, -0.284496736, 1.421413741, -1.453152027, 1.061405429)


def erf(x: np.ndarray) -> np.ndarray:
    """Error function to 1.5e-7 (A&S 7.1.26), odd extension of erfc on x >= 0."""
    ax = np.abs(x)
    t = 1.0 / (1.0 + _P * ax)
    poly = t * (_A[0] + t * (_A[1] + t * (_A[2] + t * (_A[3] + t * _A[4]))))
    return np.copysign(1.0 - poly * np.exp(-ax * ax), x)


# (hypothesis, point) pairs per block of the numpy model: its ~40 float32 temporaries then stay in a
# core's L2 cache (measured on the 2-core CPU: (40, 81, 200) pairs in 61 ms by blocks vs 118 ms whole;
# elementwise, so the numbers are the same).
PAIR_BLOCK = 1 << 15


def world_blocks(W: int, per_world: int, block: int | None = None) -> list:
    """Slices of the W worlds, each of ~`block` (default PAIR_BLOCK) elements at `per_world`
    elements a world, at least one world each."""
    step = max((block or PAIR_BLOCK) // max(per_world, 1), 1)
    return [slice(w0, w0 + step) for w0 in range(0, W, step)]


def pair_blocks(W: int, H: int, N: int, block: int | None = None):
    """(world slice, hypothesis slice) blocks covering a (W,H,N) array once, ~`block` (default
    PAIR_BLOCK) elements each: whole worlds where one world holds fewer, else runs of hypotheses of
    one world."""
    block = block or PAIR_BLOCK
    if H * N <= block:
        for w in world_blocks(W, H * N, block):
            yield w, slice(None)
    else:
        for w0 in range(W):
            for h in world_blocks(H, N, block):
                yield slice(w0, w0 + 1), h


def source_bounds(plume_cfg: PlumeConfig, z_max: float = SOURCE_Z_MAX) -> tuple:
    """The parameter space P: ((0, L_x), (0, L_y), (0, z_max)) [m]."""
    lx, ly, _ = plume_cfg.domain
    return ((0.0, float(lx)), (0.0, float(ly)), (0.0, float(z_max)))


def check_bounds(bounds) -> np.ndarray:
    """Bounds as a (3, 2) float array; each row lo < hi."""
    b = np.asarray(bounds, dtype=float)
    if b.shape != (3, 2) or not np.all(np.isfinite(b)) or np.any(b[:, 1] <= b[:, 0]):
        raise ConfigError(f"bounds = {bounds!r} must be three finite (lo, hi) pairs with lo < hi")
    return b


class ForwardModel:
    """C(r_j; theta) for many hypotheses theta at many sensor points, batched over worlds; with the
    "warp" backend on `device`.

    Inputs may be any float dtype; the pairwise model runs in float32 (numpy's float64 exp is an
    order of magnitude slower, and 7 digits are far below the model's own error), results are float64.
    """

    def __init__(self, plume_cfg: PlumeConfig, cfg: ForwardConfig = ForwardConfig(), device: str = "cpu"):
        self.plume_cfg = plume_cfg
        self.cfg = cfg
        self.device = resolve_device(device)
        self.q = float(plume_cfg.emission_rate)
        self.var0 = float(plume_cfg.sigma0 ** 2 + plume_cfg.release_jitter ** 2)
        spread = 2.0 if plume_cfg.langevin else 1.0                  # puff growth (+ Langevin centre spread)
        self.var_rate = tuple(float(2.0 * k * spread) for k in plume_cfg.eddy_diffusivity)
        self.a_b = float(plume_cfg.buoyancy)
        self.c_b = float(plume_cfg.buoyancy_decay)
        self.max_age = float(cfg.max_age if cfg.max_age is not None else
                             plume_cfg.puff_capacity * plume_cfg.release_interval)
        self._native_plume = forward_native.Plume(forward_native.parameters(self, _P, _A))
        self.params = K.PlumeParams()
        for name, value in (("q", self.q), ("var0", self.var0), ("var_rate", wp.vec3(*self.var_rate)),
                            ("a_b", self.a_b), ("c_b", self.c_b), ("max_age", self.max_age),
                            ("min_speed", float(cfg.min_wind_speed))):
            setattr(self.params, name, value)
        # on a GPU every estimator kernel, allocation and copy goes to torch's current stream, in order
        # with the torch work of the device estimators (particle filter, planner) and apart from the plume's
        self._on_gpu = self.device != "cpu" and cfg.backend == "warp"

    def scope(self):
        """A context in which Warp works on the estimators' stream (torch's current one; nothing on the
        CPU)."""
        return on_torch_stream(self.device) if self._on_gpu else contextlib.nullcontext()

    # --- public API ---
    def predict(self, points, wind, hypotheses) -> np.ndarray:
        """points (W,N,3), wind (W,3) or (W,N,3), hypotheses (W,H,3) -> C (W,H,N) [kg/m^3]."""
        if self.cfg.backend == "warp":
            return self.predict_uploaded(points, wind, hypotheses).cpu().numpy()
        r, u, th = self._inputs(points, wind, hypotheses)
        u = self._floor_speed(np.asarray(u)[:, None])                 # (W,1,N,3)
        axes = lambda x: [np.ascontiguousarray(x[..., i]) for i in range(3)]   # (W,1,N) each, unit stride
        r_axes, u_axes = axes(r[:, None]), axes(u)
        out = np.empty((th.shape[0], th.shape[1], r.shape[1]))
        for w, h in pair_blocks(*out.shape):
            out[w, h] = self._pairs([x[w] for x in r_axes], [x[w] for x in u_axes], th[w, h])
        return out

    def predict_on_device(self, points, wind, hypotheses):
        """predict() over torch tensors on the model's device, without a transfer: points (W,N,3),
        wind (W,3) or (W,N,3), hypotheses (W,H,3), any float dtype (float64 read where it lies, strided
        or not) -> C (W,H,N) float64 tensor. The kernel runs on torch's stream, in order with the torch
        work around it. Needs the "warp" backend."""
        if self.cfg.backend != "warp":
            raise ConfigError(f"ForwardModel.predict_on_device needs backend 'warp' (got {self.cfg.backend!r})")
        r, u, th = (x.to(torch.float64) for x in (points, wind, hypotheses))
        if u.dim() == 2:
            u = u[:, None, :].expand_as(r)                           # one wind a world: read in place
        out = torch.empty((th.shape[0], th.shape[1], r.shape[1]), dtype=torch.float64, device=r.device)
        with self.scope():
            launch(K.predict, out.shape, [r, u, th, self.params, out], self.device)
        return out

    def predict_uploaded(self, points, wind, hypotheses):
        """predict() of host arrays, left on the model's device: the three inputs in one upload, then
        predict_on_device -> C (W,H,N) float64 tensor. Needs the "warp" backend."""
        r, u, th = self._inputs(points, wind, hypotheses)
        n = r.shape[0] * r.shape[1]
        packed = upload(np.concatenate([r.reshape(-1, 3), u.reshape(-1, 3), th.reshape(-1, 3)]).astype(np.float64),
                        self.device)
        return self.predict_on_device(packed[:n].view(r.shape), packed[n:2 * n].view(r.shape),
                                      packed[2 * n:].view(th.shape))

    def at(self, points, wind, theta) -> np.ndarray:
        """points (W,P,3), wind (W,3), theta (W,3) -> C (W,P) [kg/m^3] for one hypothesis per world."""
        th = np.asarray(theta, dtype=float)
        if th.ndim != 2 or th.shape[-1] != 3:
            raise ValueError(f"theta {th.shape} must be (W,3)")
        return self.predict(points, wind, th[:, None, :])[:, 0, :]

    def upload_window(self, y_centred, mask, points, wind) -> wp.array:
        """Window samples for correlation() as one device array (W,N,8): the observations centred
        over the samples where mask (W,N) is True (mle.centred; 0 elsewhere), the mask, the points
        (W,N,3) and the winds (W,N,3). Needs the "warp" backend."""
        if self.cfg.backend != "warp":
            raise ConfigError(f"ForwardModel.upload_window needs backend 'warp' (got {self.cfg.backend!r})")
        r, u, _ = self._inputs(points, wind, np.zeros((np.shape(points)[0], 0, 3)))
        yc = np.asarray(y_centred, dtype=float)
        m = np.asarray(mask, dtype=bool)
        if yc.shape != r.shape[:2] or m.shape != yc.shape:
            raise ValueError(f"y_centred {yc.shape} and mask {m.shape} must be (W,N) with points {r.shape}")
        packed = np.concatenate([yc[..., None], m[..., None], r, u], axis=2).astype(np.float32)
        with self.scope():
            return wp.array(packed, dtype=float, device=self.device)

    def correlation(self, window: wp.array, hypotheses, eps_mle: float, nonnegative: bool,
                    todo=None) -> np.ndarray:
        """Eq. (proj_mle) of hypotheses (W,H,3) against an upload_window() -> (W,H) float64: the same
        score as mle.projected_correlation(Y, self.predict(points, wind, hypotheses), ...), without
        the (W,H,N) predictions (a block of threads sums each hypothesis over the window), with one transfer
        each way per call. todo (W,H) bool, optional: only those hypotheses are evaluated, the others
        score 0. The host's handle on the kernel that the device search (mle_device.py) runs: a
        search loop over these scores is what that search is tested against."""
        th = np.asarray(hypotheses, dtype=np.float32)
        if th.ndim != 3 or th.shape[2] != 3 or th.shape[0] != window.shape[0]:
            raise ValueError(f"hypotheses {th.shape} must be (W,H,3) with a window of {window.shape[0]} worlds")
        todo = np.ones(th.shape[:2], bool) if todo is None else np.asarray(todo, dtype=bool)
        if todo.shape != th.shape[:2]:
            raise ValueError(f"todo {todo.shape} must be (W,H) with hypotheses {th.shape}")
        packed = np.concatenate([th, todo[..., None].astype(np.float32)], axis=2)
        with self.scope():
            score = wp.empty(th.shape[:2], dtype=wp.float64, device=self.device)
            launch(K.correlation, score.shape, [window, wp.array(packed, dtype=float, device=self.device),
                                                float(eps_mle), int(bool(nonnegative)), self.params, score],
                   self.device, block_dim=K.score_lanes(self.device))
            return score.numpy()

    def cache(self, shape: tuple) -> wp.array:
        """A zeroed device cache of predictions (W,H,N) for predict_into / cached_correlation."""
        with self.scope():
            return wp.zeros(shape, dtype=float, device=self.device)

    def predict_into(self, cache: wp.array, samples, hypotheses: wp.array) -> None:
        """cache[row, h, slot] = C(r; hypotheses[h]) in wind u for the new samples (n, 9) float64 (row,
        slot, y, r, u), a device tensor as DeviceWindow.write returns it; hypotheses a device vec3 array
        (H,) (e.g. from self.vectors)."""
        with self.scope():
            launch(K.predict_into, (samples.shape[0], hypotheses.shape[0]), [samples, hypotheses, self.params, cache],
                   self.device)

    def cached_correlation(self, cache: wp.array, rows, window: wp.array, eps_mle: float,
                           nonnegative: bool, out: wp.array | None = None) -> wp.array:
        """Eq. (proj_mle) of the cached predictions of worlds rows (n,) against an upload_window()
        of n worlds -> a device array (n,H) float64 (`out` if given; the score of
        mle.projected_correlation on the same numbers)."""
        rows = np.asarray(rows, dtype=np.int32).reshape(-1)
        if window.shape[0] != rows.size or window.shape[1] != cache.shape[2]:
            raise ValueError(f"window {window.shape} must hold {rows.size} worlds of {cache.shape[2]} slots")
        with self.scope():
            score = wp.empty((rows.size, cache.shape[1]), dtype=wp.float64, device=self.device) if out is None else out
            launch(K.cached_correlation, score.shape, [cache, upload(rows, self.device), window, float(eps_mle),
                                                      int(bool(nonnegative)), score], self.device)
        return score

    def vectors(self, x) -> wp.array:
        """Points (H,3) as a device vec3 array (H,), e.g. a fixed grid of hypotheses."""
        with self.scope():
            return self._vec3(np.asarray(x, dtype=np.float32).reshape(-1, 3))

    # --- conversions ---
    @staticmethod
    def _inputs(points, wind, hypotheses) -> tuple:
        """float32 points (W,N,3), per-point wind (W,N,3) and hypotheses (W,H,3), shapes checked."""
        r = np.asarray(points, dtype=np.float32)
        th = np.asarray(hypotheses, dtype=np.float32)
        u = np.asarray(wind, dtype=np.float32)
        if r.ndim != 3 or r.shape[-1] != 3 or th.ndim != 3 or th.shape[-1] != 3 or th.shape[0] != r.shape[0]:
            raise ValueError(f"points {r.shape} and hypotheses {th.shape} must be (W,N,3) and (W,H,3)")
        if u.shape == (r.shape[0], 3):
            u = np.broadcast_to(u[:, None, :], r.shape)
        elif u.shape != r.shape:
            raise ValueError(f"wind {u.shape} must be (W,3) or (W,N,3) with points {r.shape}")
        return r, u, th

    def _vec3(self, x: np.ndarray) -> wp.array:
        return wp.array(np.ascontiguousarray(x, dtype=np.float32), dtype=wp.vec3, device=self.device)

    # --- the model ---
    def _pairs(self, r, u, th) -> np.ndarray:
        """C for points r = (x, y, z) and floored winds u = (ux, uy, uz), each (W,1,N), and hypotheses
        th (W,H,3) -> (W,H,N) float32: _plume's numbers, from its native loops (forward_native.py)."""
        axes = lambda x: [a[:, 0] for a in x]                           # three (W, N) views
        return self._native_plume(axes(r), axes(u), th)

    def _pairs_numpy(self, r, u, th) -> np.ndarray:
        """_pairs by numpy's array operations (the reference the native loops are tested against)."""
        d = [r[i] - th[:, :, None, i] for i in range(3)]              # r - theta, each (W,H,N)
        zsum = r[2] + th[:, :, None, 2]                               # r_z + theta_z, for the image
        with np.errstate(over="ignore", invalid="ignore"):            # absurd winds give inf/NaN, not noise
            return self._plume(d, zsum, u)

    def _floor_speed(self, u: np.ndarray) -> np.ndarray:
        """Raise |u| to min_wind_speed, keeping the direction (+x for an exact zero)."""
        speed = np.sqrt(np.sum(u.astype(np.float64) ** 2, axis=-1, keepdims=True)).astype(np.float32)
        vmin = self.cfg.min_wind_speed
        calm = np.zeros_like(u)
        calm[..., 0] = vmin
        scaled = u * (vmin / np.maximum(speed, np.float32(1e-30)))
        return np.where(speed >= vmin, u, np.where(speed > 0, scaled, calm))

    def _plume(self, d, zsum, u) -> np.ndarray:
        """Mean concentration, Eq. (puff_conc_final) integrated over release times (module docstring).

        d: (dx, dy, dz) = r - theta, zsum = r_z + theta_z, u: wind (ux, uy, uz); all broadcast together.
        Terms of the wind alone are formed once per point, terms shared by the real puff and its
        image once per pair (the same operations as term by term, so the same numbers).
        """
        ux, uy, uz = u
        dx, dy, dz = d
        uxx, uyy = ux * ux, uy * uy
        a0 = np.clip((dx * ux + dy * uy + dz * uz) / (uxx + uyy + uz * uz), 0.0, self.max_age)
        vx = self.var0 + self.var_rate[0] * a0                        # sigma^2 per axis at age a0
        vy = self.var0 + self.var_rate[1] * a0
        vz = self.var0 + self.var_rate[2] * a0
        decay = np.exp(-self.c_b * a0)
        rise = (self.a_b / self.c_b) * (1.0 - decay) if self.c_b > 0 else self.a_b * a0
        wz = uz + self.a_b * decay                                    # vertical speed of the centre at a0
        # horizontal residuals about the centre x(a0), as terms of E(s) = (bb - 2 bv s + vv s^2) / 2
        ex, ey = dx - ux * a0, dy - uy * a0
        bb = ex * ex / vx + ey * ey / vy
        bv = ex * ux / vx + ey * uy / vy
        vv = np.maximum(uxx / vx + uyy / vy + wz * wz / vz, 1e-12)
        uz_a0 = uz * a0
        ez = dz - uz_a0 - rise                                        # real puff, centre rising at +wz
        ei = zsum + uz_a0 + rise                                      # image puff at -z, moving at -wz
        width = np.sqrt(2.0 / vv)                                     # sqrt(2) * std of the Gaussian in s
        ages = (-a0, self.max_age - a0)                               # s = a - a0 at the ages 0 and A
        real = self._age_integral(bb + ez * ez / vz, bv + ez * wz / vz, vv, width, ages)
        image = self._age_integral(bb + ei * ei / vz, bv - ei * wz / vz, vv, width, ages)
        norm = self.q / ((2.0 * math.pi) ** 1.5) / np.sqrt(vx * vy * vz)
        return norm * (real + image)

    @staticmethod
    def _age_integral(bb, bv, vv, width, ages):
        """int_0^A exp(-E) da, E = (bb - 2 bv s + vv s^2) / 2, s = a - a0: an exact Gaussian in s of
        width sqrt(2 / vv), between ages = (s at a = 0, s at a = A)."""
        s_star = bv / vv                                              # closest approach, relative to a0
        e_min = 0.5 * np.maximum(bb - bv * s_star, 0.0)
        lo = (ages[0] - s_star) / width
        hi = (ages[1] - s_star) / width
        return np.exp(-e_min) * (0.5 * math.sqrt(math.pi)) * width * (erf(hi) - erf(lo))
