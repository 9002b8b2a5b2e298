"""The particle filter of Eq. (pf_update) with its ensembles on the forward model's device.

ParticleFilter (particle_filter.py) keeps the ensembles in numpy; this one, selected by the forward
model's "warp" backend, keeps them in torch tensors on the plume's device: an update weighs each
world's particles in one Warp kernel (weigh: the float32 forward model, the likelihood and the
log-sum-exp normalisation, a block of lanes a world) and a resampling moves them in another
(resample_rows, after torch's systematic search), the draws come from per-world Philox streams
(gsl_mujoco.philox), and the W1 shift of Eq. (r_emd) is computed there too (posterior_shift), so
the ensembles never cross to the host. The equations and the order of the steps are those of
ParticleFilter, so for the same ensembles an update gives the same weights up to float64 round-off;
the draws are not numpy's, so a run is not the numpy filter's run.
"""
from __future__ import annotations

import math

import numpy as np
import torch
import warp as wp

from ..config import ConfigError, PlumeConfig, SensorConfig
from ..config._validate import check_int
from ..config.estimation import ForwardConfig, ParticleFilterConfig
from ..philox import Streams
from ..warp_launch import launch
from ..warp_util import block_lanes, upload
from . import forward_kernels as K
from .forward import ForwardModel, check_bounds, source_bounds
from .particle_filter import binned_entropy, defensive_counts, update_inputs

__all__ = ["DeviceParticleFilter", "systematic_resample_torch", "merged_w1"]

# Lanes (threads of a block) that weigh one world's particles on a card (ours: 8 blocks of a warp on
# an SM's scheduler; the 2 000 particles are then ~8 a lane). The CPU runs one lane.
PARTICLE_LANES = 256
_TWO_PI = wp.constant(wp.float64(2.0 * math.pi))


def systematic_resample_torch(weights: torch.Tensor, offsets: torch.Tensor) -> torch.Tensor:
    """Indices (n,Np) of systematic resampling of each row of weights (n,Np) with one offset in [0, 1)
    per row (particle_filter.systematic_resample, one batched search)."""
    n = weights.shape[1]
    cum = torch.cumsum(weights, dim=1)
    cum = cum / cum[:, -1:]
    cum[:, -1] = 1.0                                                 # guard against round-off
    u = (offsets[:, None] + torch.arange(n, dtype=weights.dtype, device=weights.device)[None, :]) / n
    return torch.searchsorted(cum, u, right=True).clamp_(max=n - 1)


def merged_w1(x_a: torch.Tensor, w_a: torch.Tensor, x_b: torch.Tensor, w_b: torch.Tensor) -> torch.Tensor:
    """sum over the 3 coordinates of the 1-D W1 between the weighted clouds x_a (n,N,3), w_a (n,N) and
    x_b (n,M,3), w_b (n,M) (weights normalised here) -> (n,): on the merged sorted support,
    sum_i |F_a(z_i) - F_b(z_i)| (z_{i+1} - z_i) (rewards.wasserstein1_weighted); tied points have
    no gap between them, so their order does not matter."""
    x = torch.cat([x_a, x_b], dim=1).transpose(1, 2)                # (n,3,N+M): each axis' points in a row
    signed = torch.cat([w_a / w_a.sum(dim=1, keepdim=True), -w_b / w_b.sum(dim=1, keepdim=True)], dim=1)
    z, order = torch.sort(x, dim=2)
    return sorted_w1(order, z[:, :, 1:] - z[:, :, :-1], signed)


def sorted_w1(order: torch.Tensor, gaps: torch.Tensor, signed: torch.Tensor) -> torch.Tensor:
    """merged_w1 of two weightings of one cloud from its sort along each axis, order (n,3,N) and gaps
    (n,3,N-1) between consecutive sorted coordinates, and the difference of the normalised weights
    signed (n,N): sum_i |F_a(z_i) - F_b(z_i)| (z_{i+1} - z_i) (rewards.sorted_w1_sum). The axes are
    rows, so that the CDF is a scan along the innermost dimension (a strided scan is several times
    slower on a card)."""
    cdf = torch.cumsum(torch.gather(signed[:, None, :].expand_as(order), 2, order), dim=2)
    return (cdf[:, :, :-1].abs() * gaps).sum(dim=(1, 2))


@wp.kernel
def weigh(particles: wp.array2d(dtype=wp.vec3d), weights: wp.array2d(dtype=wp.float64),
          rows: wp.array(dtype=wp.int64), data: wp.array2d(dtype=wp.float64), forgetting: wp.float64,
          bias: wp.float64, var_abs: wp.float64, rel: wp.float64, ess_limit: wp.float64, m: K.PlumeParams,
          logw: wp.array2d(dtype=wp.float64), low: wp.array(dtype=wp.int32)):
    """Eq. (pf_update) for world rows[i] and its sample data[i] = (y, r, u), a block of lanes a world
    (launch_tiled; each lane every block_dim-th particle): ln w_k <- forgetting ln w_k + ln p(y | theta_k)
    (ParticleFilter.log_likelihood, C from the float32 forward kernel), normalised by log-sum-exp; a
    world whose likelihood is -inf (or NaN) for every particle keeps its weights. low[i] = 1 where the
    new weights' ESS 1 / sum w^2 is below ess_limit."""
    i, lane = wp.tid()
    w = int(rows[i])
    y = data[i, 0]
    r = wp.vec3(wp.float32(data[i, 1]), wp.float32(data[i, 2]), wp.float32(data[i, 3]))
    u = wp.vec3(wp.float32(data[i, 4]), wp.float32(data[i, 5]), wp.float32(data[i, 6]))
    lanes = wp.block_dim()
    top = wp.float64(-wp.inf)
    for k in range(lane, weights.shape[1], lanes):
        p = particles[w, k]
        theta = wp.vec3(wp.float32(p[0]), wp.float32(p[1]), wp.float32(p[2]))
        c = wp.float64(K.concentration(r, u, theta, m))
        var = wp.max(var_abs + (rel * c) * (rel * c), wp.float64(1e-30))
        res = (y - bias) - c
        ll = wp.float64(-0.5) * res * res / var - wp.float64(0.5) * wp.log(_TWO_PI * var)
        if wp.isnan(ll):
            ll = wp.float64(-wp.inf)
        logw[i, k] = forgetting * wp.log(weights[w, k]) + ll
        top = wp.max(top, logw[i, k])
    top = wp.tile_max(wp.tile(top))[0]
    if not wp.isfinite(top):                 # the measurement explains nothing: the weights stay
        if lane == 0:
            low[i] = 0
        return
    total = wp.float64(0.0)
    for k in range(lane, weights.shape[1], lanes):
        total += wp.exp(logw[i, k] - top)
    total = wp.tile_sum(wp.tile(total))[0]
    squares = wp.float64(0.0)
    for k in range(lane, weights.shape[1], lanes):
        x = wp.exp(logw[i, k] - top) / total
        weights[w, k] = x
        squares += x * x
    squares = wp.tile_sum(wp.tile(squares))[0]
    if lane == 0:
        low[i] = wp.where(wp.float64(1.0) / squares < ess_limit, 1, 0)


@wp.kernel
def moments(particles: wp.array2d(dtype=wp.vec3d), weights: wp.array2d(dtype=wp.float64),
            out: wp.array2d(dtype=wp.float64)):
    """out[w] = (sum_i w_i theta_i, -sum_i w_i ln w_i) of world w's ensemble (0 ln 0 = 0), a block of
    lanes a world (launch_tiled; each lane every block_dim-th particle)."""
    w, lane = wp.tid()
    total = wp.vec3d()
    entropy = wp.float64(0.0)
    for k in range(lane, weights.shape[1], wp.block_dim()):
        x = weights[w, k]
        total += x * particles[w, k]
        if x > wp.float64(0.0):
            entropy -= x * wp.log(x)
    est = wp.tile_sum(wp.tile(total), axis=1)
    entropy = wp.tile_sum(wp.tile(entropy))[0]
    if lane == 0:
        for c in range(3):
            out[w, c] = est[c]
        out[w, 3] = entropy


@wp.kernel
def resample_rows(weights: wp.array2d(dtype=wp.float64), before: wp.array2d(dtype=wp.vec3d),
                  rows: wp.array(dtype=wp.int64), picks: wp.array2d(dtype=wp.int64),
                  jitter: wp.array2d(dtype=wp.vec3d), fresh: wp.array2d(dtype=wp.vec3d),
                  near: wp.array2d(dtype=wp.vec3d), anchors: wp.array(dtype=wp.vec3d),
                  lo: wp.vec3d, hi: wp.vec3d, jitter_scale: wp.float64, jitter_min: wp.float64,
                  anchor_std: wp.float64, n_anchor: int, n_def: int, w_kept: wp.float64, w_def: wp.float64,
                  particles: wp.array2d(dtype=wp.vec3d)):
    """ParticleFilter._resample and _redraw_defensive for world rows[i] from its draws, a block of lanes
    a world (launch_tiled): the particles before[w] picked by systematic resampling (picks), jittered by
    the weighted spread (jitter: standard normals, std = max(jitter_scale spread, jitter_min) per
    axis) and clipped to [lo, hi]; then the last n_def particles (n_def = 0: none) from the prior
    (fresh: uniforms), the first n_anchor of them around the row's anchor where it is finite (near:
    standard normals, clipped), weighted w_def each and the others w_kept."""
    i, lane = wp.tid()
    w = int(rows[i])
    n = weights.shape[1]
    lanes = wp.block_dim()
    total = wp.vec3d()
    for k in range(lane, n, lanes):
        total += weights[w, k] * before[w, k]
    est = wp.tile_sum(wp.tile(total), axis=1)
    mean = wp.vec3d(est[0], est[1], est[2])
    spread = wp.vec3d()
    for k in range(lane, n, lanes):
        d = before[w, k] - mean
        spread += weights[w, k] * wp.cw_mul(d, d)
    var = wp.tile_sum(wp.tile(spread), axis=1)
    std = wp.vec3d()
    for a in range(3):
        std[a] = wp.max(wp.sqrt(var[a]) * jitter_scale, jitter_min)
    anchor = anchors[i]
    finite = wp.isfinite(anchor)
    for k in range(lane, n, lanes):
        j = k - (n - n_def)
        if n_def > 0 and j >= 0:
            x = lo + wp.cw_mul(hi - lo, fresh[i, j])
            if j < n_anchor and finite:
                x = wp.max(wp.min(anchor + anchor_std * near[i, j], hi), lo)
            weights[w, k] = w_def
        else:
            x = wp.max(wp.min(before[w, picks[i, k]] + wp.cw_mul(jitter[i, k], std), hi), lo)
            weights[w, k] = w_kept
        particles[w, k] = x


class DeviceParticleFilter:
    """ParticleFilter's interface and equations over ensembles on `device` (module doc). Each world
    draws from its own Philox stream (`seed`: one int, split per world, or one per world)."""

    def __init__(self, cfg: ParticleFilterConfig, plume_cfg: PlumeConfig, nworld: int = 1, bounds=None,
                 seed=0, sensor_cfg: SensorConfig | None = None,
                 forward_cfg: ForwardConfig = ForwardConfig(backend="warp"), device: str = "cpu"):
        check_int("nworld", nworld, 1)
        if forward_cfg.backend != "warp":
            raise ConfigError(f"DeviceParticleFilter needs forward.backend 'warp' (got {forward_cfg.backend!r})")
        self.cfg, self.nworld = cfg, int(nworld)
        self.sensor_cfg = sensor_cfg or SensorConfig()
        self.bounds = check_bounds(source_bounds(plume_cfg) if bounds is None else bounds)
        self.forward = ForwardModel(plume_cfg, forward_cfg, device)
        self.streams = Streams(seed, self.nworld, self.forward.device)
        self.dev = self.streams.torch_device
        self._lo, self._hi = (torch.as_tensor(self.bounds[:, i], device=self.dev) for i in (0, 1))
        self._lo_vec, self._hi_vec = (wp.vec3d(*self.bounds[:, i]) for i in (0, 1))     # resample_rows's clip
        W, n = self.nworld, cfg.particles
        f64 = dict(dtype=torch.float64, device=self.dev)
        self._particles, self._weights = torch.zeros((W, n, 3), **f64), torch.full((W, n), 1.0 / n, **f64)
        self._particles_before, self._weights_before = torch.zeros((W, n, 3), **f64), torch.zeros((W, n), **f64)
        self.resampled = np.zeros(W, dtype=bool)
        # the particles' sort along each axis (order, gaps: axes as rows) for posterior_shift, until they
        # move; and whether a world's particles are those of its posterior before (then _particles_before
        # is stale: it is written only where the particles move, at a resampling)
        self._order = torch.zeros((W, 3, n), dtype=torch.int64, device=self.dev)
        self._gaps = torch.zeros((W, 3, n - 1), **f64)
        self._order_stale = np.ones(W, dtype=bool)
        self._same_support = np.ones(W, dtype=bool)
        self._moments = None             # estimate and entropy on the host, until the ensembles change
        self._logw = torch.empty((W, n), **f64)                         # weigh's log-weights
        self._lanes = block_lanes(self.forward.device, PARTICLE_LANES)
        self.reset()

    # --- views on the host ---
    @property
    def particles(self) -> np.ndarray:
        return self._particles.cpu().numpy()

    @property
    def weights(self) -> np.ndarray:
        return self._weights.cpu().numpy()

    @property
    def estimate(self) -> np.ndarray:
        """theta_PF = sum_i w_i theta_i (W,3) [m]."""
        return self._host_moments()[:, :3].copy()

    @property
    def entropy(self) -> np.ndarray:
        """H = -sum_i w_i ln w_i (W,) [nats], 0 ln 0 = 0."""
        return self._host_moments()[:, 3].copy()

    def _host_moments(self) -> np.ndarray:
        """(W,4): the estimate and the entropy, read back together once per change of the ensembles
        (update and reset clear them): the loop reads both every step."""
        if self._moments is None:
            out = torch.empty((self.nworld, 4), dtype=torch.float64, device=self.dev)
            with self.forward.scope():
                launch(moments, self.nworld, [self._particles, self._weights, out], self.forward.device,
                       block_dim=self._lanes)
            self._moments = out.cpu().numpy()
        return self._moments

    @property
    def spatial_entropy(self) -> np.ndarray:
        """binned_entropy of the ensembles (W,) [nats] (on the host: for analysis, not the loop)."""
        return binned_entropy(self.particles, self.weights, self.bounds, self.cfg.entropy_bins)

    @property
    def ess(self) -> np.ndarray:
        """Effective sample size 1 / sum_i w_i^2 (W,)."""
        return (1.0 / (self._weights ** 2).sum(dim=1)).cpu().numpy()

    def posterior_shift(self, worlds) -> np.ndarray:
        """Delta W1 of Eq. (r_emd) (n,) of the worlds (n,) between their posterior before the latest
        update (or reset) and now, computed on the device: from the particles' cached sort where they
        did not move (sorted_w1), on the merged clouds where they were resampled (merged_w1)."""
        rows = np.asarray(worlds, dtype=np.int64).reshape(-1)
        if rows.size == 0:
            return np.zeros(0)
        same = self._same_support[rows]
        self._sort(rows[same])
        index = upload(np.concatenate([rows[same], np.flatnonzero(same), rows[~same], np.flatnonzero(~same)]), self.dev)
        k = int(same.sum())
        kept, at_kept, moved, at_moved = index[:k], index[k:2 * k], index[2 * k:rows.size + k], index[rows.size + k:]
        unit = lambda w: w / w.sum(dim=1, keepdim=True)
        out = torch.empty(rows.size, dtype=torch.float64, device=self.dev)
        if k:
            out[at_kept] = sorted_w1(self._order[kept], self._gaps[kept],
                                     unit(self._weights[kept]) - unit(self._weights_before[kept]))
        if k < rows.size:
            out[at_moved] = merged_w1(self._particles[moved], self._weights[moved], self._particles_before[moved],
                                      self._weights_before[moved])
        return out.cpu().numpy()

    def _sort(self, rows: np.ndarray) -> None:
        """Refresh the cached sort of the worlds rows whose particles moved since it was taken."""
        stale = rows[self._order_stale[rows]]
        if stale.size == 0:
            return
        index = upload(stale, self.dev)
        z, self._order[index] = torch.sort(self._particles[index].transpose(1, 2), dim=2)
        self._gaps[index] = z[:, :, 1:] - z[:, :, :-1]
        self._order_stale[stale] = False

    # --- updates ---
    def reset(self, worlds=None, seeds=None) -> None:
        """Uniform prior over the bounds for the given worlds (all if None); seeds (W,) (full
        length, optional) restart those worlds' random streams."""
        idx = np.arange(self.nworld) if worlds is None else np.atleast_1d(np.asarray(worlds, dtype=np.int64))
        if idx.size == 0:
            return
        self._moments = None
        if seeds is not None:
            self.streams.reseed(idx, np.asarray(seeds, dtype=np.int64).reshape(-1)[idx])
        n = self.cfg.particles
        rows = upload(idx, self.dev)
        self._particles[rows] = self._particles_before[rows] = self._uniform_in_bounds(rows, n)
        self._weights[rows] = self._weights_before[rows] = 1.0 / n
        self.resampled[idx] = False
        self._order_stale[idx], self._same_support[idx] = True, True

    def _uniform_in_bounds(self, rows: torch.Tensor, m: int) -> torch.Tensor:
        """m uniform points in the bounds for each of the worlds rows (already on the device)."""
        return self._lo + (self._hi - self._lo) * self.streams.uniform(rows, 3 * m).view(len(rows), m, 3)

    def update(self, y, r, wind, mask=None, anchor=None) -> None:
        """ParticleFilter.update: weigh by y (W,) at r (W,3) in wind (W,3) for the masked worlds, then
        resample those whose ESS fell below ess_threshold * N_p (anchor (W,3): see ParticleFilter)."""
        y, r, wind, mask = update_inputs(y, r, wind, mask, self.nworld)
        self._moments = None
        self.resampled = np.zeros(self.nworld, dtype=bool)
        masked_idx = np.flatnonzero(mask)
        idx = np.flatnonzero(mask & np.all(np.isfinite(r), axis=1) & np.all(np.isfinite(wind), axis=1))
        # one upload: both index lists (exact in float64) and the rows' (y, r, wind)
        m, n = masked_idx.size, idx.size
        packed = upload(np.concatenate([masked_idx, idx, np.concatenate([y[idx, None], r[idx], wind[idx]],
                                                                         axis=1).reshape(-1)]), self.dev)
        index = packed[:m + n].long()
        masked, rows = index[:m], index[m:]
        self._weights_before[masked] = self._weights[masked]
        self._same_support[masked_idx] = True
        if n == 0:
            return
        cfg, s = self.cfg, self.sensor_cfg
        flags = torch.empty(n, dtype=torch.int32, device=self.dev)
        with self.forward.scope():                                   # one launch weighs every row
            launch(weigh, n, [self._particles, self._weights, rows, packed[m + n:].view(n, 7), cfg.forgetting, s.bias,
                              s.noise_std ** 2 + cfg.model_error_abs ** 2, cfg.model_error_rel,
                              cfg.ess_threshold * cfg.particles, self.forward.params, self._logw[:n], flags],
                   self.forward.device, block_dim=self._lanes)
        low = idx[flags.cpu().numpy() > 0]
        if low.size:
            self._resample(low, None if anchor is None else np.asarray(anchor, dtype=float).reshape(-1, 3)[low])

    def _resample(self, idx: np.ndarray, anchor=None) -> None:
        """ParticleFilter._resample and _redraw_defensive: systematic resampling with Gaussian jitter,
        clipped to the bounds, then the defensive particles; the draws in ParticleFilter's order,
        the rest one kernel (resample_rows)."""
        rows, cfg, n = upload(idx, self.dev), self.cfg, self.cfg.particles
        w = self._weights[rows]
        self._particles_before[rows] = self._particles[rows]
        self._order_stale[idx], self._same_support[idx] = True, False
        n_anchor, n_def = defensive_counts(cfg)
        if n_def >= n:
            n_def = 0                                                # nothing to hold: all weights 1 / n
        anchored = bool(n_def and anchor is not None and n_anchor)
        # the offsets, the jitter, the fresh prior points and those near the anchor: one launch
        offsets, jitter, fresh, near = self.streams.draws(rows, ("uniform", 1), ("normal", 3 * n),
                                                          ("uniform", 3 * n_def), ("normal", 3 * n_anchor * anchored))
        picks = systematic_resample_torch(w, offsets[:, 0])
        anchors = (upload(np.asarray(anchor, dtype=float), self.dev) if anchored
                   else torch.full((len(idx), 3), math.nan, dtype=torch.float64, device=self.dev))
        w_kept, w_def = ((1.0 - cfg.prior_mass) / (n - n_def), cfg.prior_mass / n_def) if n_def else (1.0 / n, 0.0)
        with self.forward.scope():
            points = lambda t: t.reshape(len(idx), -1, 3).contiguous()
            launch(resample_rows, len(idx), [
                self._weights, self._particles_before, rows, picks, points(jitter), points(fresh), points(near),
                anchors, self._lo_vec, self._hi_vec, cfg.jitter_scale, cfg.jitter_min, cfg.anchor_std, n_anchor, n_def,
                w_kept, w_def, self._particles], self.forward.device, block_dim=self._lanes)
        self.resampled[idx] = True

