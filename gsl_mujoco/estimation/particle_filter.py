"""Bayesian particle filter over source positions, Eq. (pf_update) (paper III-A-2).

Log-domain importance weights, ESS = 1 / sum w^2, systematic resampling with Gaussian jitter when
ESS < threshold * N_p, estimate = weighted mean, entropy H = -sum w ln w; batched over worlds.
Two additions of ours keep the filter able to recover from a wrong mode (see ParticleFilterConfig):
fading memory (old log-weights are scaled by `forgetting`) and a few light particles redrawn from
the prior and around an anchor estimate at each resampling.
"""
from __future__ import annotations

import math

import numpy as np

from ..config import ConfigError, PlumeConfig, SensorConfig
from ..config._validate import check_int
from ..config.estimation import ForwardConfig, ParticleFilterConfig
from ..philox import world_sequences
from ..rewards import posterior_shift
from .forward import ForwardModel, check_bounds, source_bounds

__all__ = ["ParticleFilter", "systematic_resample", "binned_entropy", "defensive_counts", "update_inputs"]


def update_inputs(y, r, wind, mask, nworld: int) -> tuple:
    """An update's y (W,), r (W,3), wind (W,3) as float arrays of those shapes and mask (W,) bool
    (None: all worlds)."""
    y, r, wind = (np.asarray(a, dtype=float) for a in (y, r, wind))
    if y.shape != (nworld,) or r.shape != (nworld, 3) or wind.shape != (nworld, 3):
        raise ConfigError(f"y {y.shape}, r {r.shape}, wind {wind.shape} must be ({nworld},), "
                          f"({nworld}, 3), ({nworld}, 3)")
    return y, r, wind, (np.ones(nworld, bool) if mask is None else np.asarray(mask, dtype=bool))


def defensive_counts(cfg: ParticleFilterConfig) -> tuple:
    """(n_anchor, n_anchor + n_prior): how many of the last particles a resampling redraws around the
    anchor, and how many in all with the prior's."""
    n = cfg.particles
    n_anchor = int(round(cfg.anchor_fraction * n))
    return n_anchor, n_anchor + int(round(cfg.prior_fraction * n))


def binned_entropy(particles: np.ndarray, weights: np.ndarray, bounds: np.ndarray, bins) -> np.ndarray:
    """Entropy (W,) [nats] of the posterior mass of particles (W,Np,3), weights (W,Np) binned on a
    grid of `bins` cells over bounds (3,2): ln(cells) for the uniform prior, 0 when one cell holds all
    mass. Unlike -sum w ln w (which restarts at ln N_p after every resampling) it tracks the
    concentration of the posterior."""
    W, nb = particles.shape[0], np.asarray(bins)
    lo, hi = bounds[:, 0], bounds[:, 1]
    cell = np.clip(((particles - lo) / (hi - lo) * nb).astype(np.int64), 0, nb - 1)
    flat = (cell[..., 0] * nb[1] + cell[..., 1]) * nb[2] + cell[..., 2]
    flat = flat + np.arange(W)[:, None] * int(nb.prod())
    mass = np.bincount(flat.ravel(), weights.ravel(), W * int(nb.prod())).reshape(W, -1)
    return -np.sum(np.where(mass > 0, mass * np.log(np.where(mass > 0, mass, 1.0)), 0.0), axis=1)


def systematic_resample(weights: np.ndarray, offsets: np.ndarray) -> np.ndarray:
    """Indices (W,Np) drawn by systematic resampling of each row of weights (W,Np) (rows sum to 1),
    with one uniform offset in [0, 1) per world, `offsets` (W,).

    All worlds are searched at once by shifting row w of the cumulative sums to [w, w + 1].
    """
    W, n = weights.shape
    cum = np.cumsum(weights, axis=1)
    cum /= cum[:, -1:]
    cum[:, -1] = 1.0                                                  # guard against round-off
    u = (np.asarray(offsets, dtype=float).reshape(W, 1) + np.arange(n)[None, :]) / n   # (W,Np) in [0,1)
    offset = np.arange(W)[:, None]
    flat = np.searchsorted((cum + offset).ravel(), (u + offset).ravel(), side="right")
    return np.minimum(flat.reshape(W, n) - offset * n, n - 1)


class ParticleFilter:
    """Weighted particle ensemble {theta_i, w_i} per world over the box `bounds`.

    Each world draws from its own random stream (`seed`: one int, split per world, or one per
    world), so what happens in one world never changes another's draws. The weights and particles
    change only through reset(), update() and its resampling: the estimate, the entropy and the
    axis order are cached per world on that basis."""

    def __init__(self, cfg: ParticleFilterConfig, plume_cfg: PlumeConfig, nworld: int = 1, bounds=None,
                 seed=0, sensor_cfg: SensorConfig | None = None,
                 forward_cfg: ForwardConfig = ForwardConfig(), device: str = "cpu"):
        check_int("nworld", nworld, 1)
        self.cfg, self.nworld = cfg, int(nworld)
        self.sensor_cfg = sensor_cfg or SensorConfig()
        self.bounds = check_bounds(source_bounds(plume_cfg) if bounds is None else bounds)
        self.forward = ForwardModel(plume_cfg, forward_cfg, device)
        self.rngs = self._streams(seed)
        W, n = self.nworld, cfg.particles
        self.particles = np.zeros((W, n, 3))
        self.weights = np.full((W, n), 1.0 / n)
        self.resampled = np.zeros(W, dtype=bool)
        self._order = np.zeros((W, n, 3), dtype=np.int64)            # axis_order's cache
        self._order_stale = np.ones(W, dtype=bool)
        # each world's posterior just before its latest update (`before`), kept in place of copies
        self._weights_before = np.zeros((W, n))
        self._particles_before = np.zeros((W, n, 3))
        self._order_before = np.zeros((W, n, 3), dtype=np.int64)
        # estimate and entropy per world, recomputed only where the weights or particles changed
        self._estimate, self._entropy = np.zeros((W, 3)), np.zeros(W)
        self._summary_stale = np.ones(W, dtype=bool)
        self.reset()

    # --- summaries ---
    @property
    def estimate(self) -> np.ndarray:
        """theta_PF = sum_i w_i theta_i (W,3) [m]."""
        self._summarise()
        return self._estimate.copy()

    @property
    def entropy(self) -> np.ndarray:
        """H = -sum_i w_i ln w_i (W,) [nats], 0 ln 0 = 0; ln N_p for uniform weights."""
        self._summarise()
        return self._entropy.copy()

    def _summarise(self) -> None:
        """Estimate and entropy of the worlds whose ensemble changed since they were last computed
        (reset, update, resampling: in a step most worlds are not tracking, so theirs stand); a row's
        numbers do not depend on which other rows are computed with it."""
        stale = np.flatnonzero(self._summary_stale)
        if stale.size == 0:
            return
        w = self.weights[stale]
        self._estimate[stale] = np.einsum("wn,wnc->wc", w, self.particles[stale])
        self._entropy[stale] = -np.sum(np.where(w > 0, w * np.log(np.where(w > 0, w, 1.0)), 0.0), axis=1)
        self._summary_stale[stale] = False

    @property
    def spatial_entropy(self) -> np.ndarray:
        """binned_entropy of the ensembles (W,) [nats] on the entropy_bins grid over the bounds."""
        return binned_entropy(self.particles, self.weights, self.bounds, self.cfg.entropy_bins)

    def posterior_shift(self, worlds) -> np.ndarray:
        """Delta W1 of Eq. (r_emd) (n,) of the worlds (n,) between their posterior before the latest
        update and now (rewards.posterior_shift with the cached sorts)."""
        worlds = np.asarray(worlds, dtype=np.int64).reshape(-1)
        particles_prev, weights_prev, order_prev = self.before
        return posterior_shift(particles_prev, weights_prev, self.particles, self.weights, self.axis_order,
                               order_prev, worlds=worlds, moved=self.resampled[worlds])

    @property
    def axis_order(self) -> np.ndarray:
        """Per world and coordinate, the stable argsort of the particles (W,Np,3), for the W1 shift of
        Eq. (r_emd). Particles only move at a reset or a resampling (12% of the tracking steps in the
        rollout benchmark), so each world's order is sorted again only after those."""
        stale = np.flatnonzero(self._order_stale)
        if stale.size:
            self._order[stale] = np.argsort(self.particles[stale], axis=1, kind="stable")
            self._order_stale[stale] = False
        return self._order

    @property
    def before(self) -> tuple:
        """(particles, weights, order) of each world just before its latest update, for the W1 shift of
        Eq. (r_emd). Kept as the update goes (its weights in every updated world, its particles and
        their axis_order only in the resampled ones, whose particles move), so that no step copies the
        whole ensemble: particles and order are current only where `resampled`."""
        return self._particles_before, self._weights_before, self._order_before

    @property
    def ess(self) -> np.ndarray:
        """Effective sample size 1 / sum_i w_i^2 (W,)."""
        return self._ess(slice(None))

    def _ess(self, rows) -> np.ndarray:
        """ess of the worlds rows only (the same numbers per row)."""
        return 1.0 / np.sum(self.weights[rows] ** 2, axis=1)

    # --- updates ---
    def _streams(self, seed) -> list:
        return [np.random.default_rng(q) for q in world_sequences(seed, self.nworld)]

    def _reseed(self, rows: np.ndarray, seeds) -> None:
        """The streams of worlds rows from their seeds (full length, one per world): world_sequences'
        per-world rule, made for those rows only."""
        seeds = np.asarray(seeds, dtype=np.int64).reshape(-1)
        if seeds.size != self.nworld:
            raise ConfigError(f"seeds has {seeds.size} entries, expected one per world ({self.nworld})")
        for w, q in zip(rows, world_sequences(seeds[rows], len(rows))):
            self.rngs[w] = np.random.default_rng(q)

    def reset(self, worlds=None, seeds=None) -> None:
        """Uniform prior over the bounds for the given worlds (all if None); seeds (W,) (full
        length, optional) restart those worlds' random streams."""
        idx = np.arange(self.nworld) if worlds is None else np.atleast_1d(np.asarray(worlds))
        if seeds is not None:
            self._reseed(idx, seeds)
        lo, hi = self.bounds[:, 0], self.bounds[:, 1]
        for w in idx:
            self.particles[w] = self.rngs[w].uniform(lo, hi, size=(self.cfg.particles, 3))
        self.weights[idx] = 1.0 / self.cfg.particles
        self.resampled[idx] = False
        self._order_stale[idx] = self._summary_stale[idx] = True

    def log_likelihood(self, y, r, wind, worlds) -> np.ndarray:
        """ln p(y | theta_i) (n,Np) of the worlds (n,): Eq. (pf_update)'s Gaussian on y - b - C(r; theta_i)
        with sigma^2 = sigma_e^2 + model_error_abs^2 + (model_error_rel C)^2 (per particle)."""
        y, r, wind = y[worlds], r[worlds], wind[worlds]
        c = self.forward.predict(r[:, None, :], wind, self.particles[worlds])[:, :, 0]  # (n,Np)
        s = self.sensor_cfg
        var = s.noise_std ** 2 + self.cfg.model_error_abs ** 2 + (self.cfg.model_error_rel * c) ** 2
        var = np.maximum(var, 1e-30)
        with np.errstate(over="ignore", invalid="ignore"):
            res = (y[:, None] - s.bias) - c
            ll = -0.5 * res * res / var - 0.5 * np.log(2.0 * math.pi * var)
        return np.where(np.isnan(ll), -np.inf, ll)

    def update(self, y, r, wind, mask=None, anchor=None) -> None:
        """Weigh by one measurement y (W,) at r (W,3) in wind (W,3) for the masked worlds, then
        resample those whose ESS fell below ess_threshold * N_p; `anchor` (W,3), optional, is where
        the anchor particles of a resampling are drawn (rows with NaN draw none). A world whose
        likelihood is -inf (or NaN) for every particle keeps its weights: the measurement explains
        nothing."""
        y, r, wind, mask = update_inputs(y, r, wind, mask, self.nworld)
        self.resampled = np.zeros(self.nworld, dtype=bool)
        masked = np.flatnonzero(mask)
        self._weights_before[masked] = self.weights[masked]
        idx = np.flatnonzero(mask & np.all(np.isfinite(r), axis=1) & np.all(np.isfinite(wind), axis=1))
        if idx.size == 0:
            return
        ll = self.log_likelihood(y, r, wind, idx)
        with np.errstate(divide="ignore"):
            logw = self.cfg.forgetting * np.log(self.weights[idx]) + ll
        top = np.max(logw, axis=1, keepdims=True)
        ok = np.isfinite(top[:, 0])
        top = np.where(ok[:, None], top, 0.0)
        w = np.exp(logw - top)                                         # log-sum-exp normalisation
        w /= np.where(ok, w.sum(axis=1), 1.0)[:, None]
        self.weights[idx[ok]] = w[ok]
        self._summary_stale[idx[ok]] = True
        low = idx[ok][self._ess(idx[ok]) < self.cfg.ess_threshold * self.cfg.particles]
        if low.size:
            self._resample(low, None if anchor is None else np.asarray(anchor, dtype=float).reshape(-1, 3)[low])

    def _resample(self, idx: np.ndarray, anchor=None) -> None:
        """Systematic resampling of worlds idx with Gaussian jitter, clipped to the bounds; then the
        defensive particles (the last ones) are redrawn, carrying prior_mass in all."""
        self._order_before[idx] = self.axis_order[idx]
        self._particles_before[idx] = self.particles[idx]
        est = np.einsum("wn,wnc->wc", self.weights[idx], self.particles[idx])
        spread = np.sqrt(np.einsum("wn,wnc->wc", self.weights[idx],
                                   (self.particles[idx] - est[:, None, :]) ** 2))           # (n,3)
        std = np.maximum(self.cfg.jitter_min, self.cfg.jitter_scale * spread)
        pick = systematic_resample(self.weights[idx], np.array([self.rngs[w].random() for w in idx]))
        new = np.take_along_axis(self.particles[idx], pick[:, :, None], axis=1)
        new += np.stack([self.rngs[w].normal(size=new.shape[1:]) for w in idx]) * std[:, None, :]
        self.particles[idx] = np.clip(new, self.bounds[:, 0], self.bounds[:, 1])
        self._redraw_defensive(idx, anchor)
        self.resampled[idx] = True
        self._order_stale[idx] = self._summary_stale[idx] = True

    def _redraw_defensive(self, idx: np.ndarray, anchor) -> None:
        """Equal weights, then the last particles of worlds idx: n_anchor around `anchor` (rows
        without a finite anchor draw from the prior instead) and n_prior from the uniform prior,
        together holding prior_mass of the weight."""
        cfg, n = self.cfg, self.cfg.particles
        n_anchor, n_def = defensive_counts(cfg)
        self.weights[idx] = 1.0 / n
        if n_def == 0 or n_def >= n:
            return
        lo, hi = self.bounds[:, 0], self.bounds[:, 1]
        for j, w in enumerate(idx):
            rng = self.rngs[w]
            fresh = rng.uniform(lo, hi, size=(n_def, 3))
            if anchor is not None and n_anchor and np.all(np.isfinite(anchor[j])):
                fresh[:n_anchor] = np.clip(anchor[j] + cfg.anchor_std * rng.normal(size=(n_anchor, 3)), lo, hi)
            self.particles[w, n - n_def:] = fresh
        self.weights[idx, :n - n_def] = (1.0 - cfg.prior_mass) / (n - n_def)
        self.weights[idx, n - n_def:] = cfg.prior_mass / n_def
