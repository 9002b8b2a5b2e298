"""Maximum likelihood source estimate by projected correlation, Eq. (proj_mle) (paper III-A-1).

A sliding window of N measurements per world; hypotheses are scored with Eq. (proj_mle) against the
forward model driven by the fractional-filtered wind, Eq. (gl_weights), recorded with each sample.
The search is coarse-to-fine: the coarse grid's predictions are cached per window slot (each new
sample costs one column of H_coarse forward evaluations), so a coarse pass is one product per
world; then `refine_levels` 3x3x3 stencils at halving spacing around the `refine_top` best points,
and a hill-climb on the fine lattice (at most `polish_steps` moves) to a local maximum. With the
forward model's "numpy" backend the refinement and the hill-climb predict each distinct position
once per search (ScoreMemo: about half the candidates repeat one), and the scores are those of the
full prediction arrays, bit for bit. With "warp" the coarse cache and the whole search live on the
model's device (mle_device.py), and so does a mirror of the window (window_device.py): each sample
goes there once, and a search takes back only its estimates.
"""
from __future__ import annotations

import numpy as np
import warp as wp

from ..config import ConfigError, PlumeConfig, SensorConfig
from ..config._validate import check_int
from ..config.estimation import ForwardConfig, MLEConfig
from . import forward as forward_model
from .forward import ForwardModel, check_bounds, source_bounds, world_blocks
from .fractional import DeviceFractionalWindFilter, FractionalWindFilter
from .mle_device import DeviceSearch
from .window_device import DeviceWindow

__all__ = ["centred", "projected_correlation", "by_worlds", "ScoreMemo", "MLE"]

_STENCIL = np.stack(np.meshgrid(*([np.array([-1.0, 0.0, 1.0])] * 3), indexing="ij"), -1).reshape(-1, 3)
_CENTRE = 13                                                    # index of (0, 0, 0) in _STENCIL


def centred(Y: np.ndarray, m: np.ndarray) -> np.ndarray:
    """Y (W,N) minus its mean over the samples with weight m = 1 (m (W,N) of 0/1 floats), 0 where
    m = 0: the centred observations of Eq. (proj_mle)."""
    return (Y - (Y * m).sum(axis=1, keepdims=True) / np.maximum(m.sum(axis=1), 1.0)[:, None]) * m


def projected_correlation(Y, A, eps_mle: float, mask=None, nonnegative: bool = False) -> np.ndarray:
    """Eq. (proj_mle): (Y.a - 1.Y 1.a / N)^2 / (a.a - (1.a)^2 / N + eps_mle) for each hypothesis.

    Y (W,N) observations, A (W,H,N) predictions a(theta), mask (W,N) bool: which samples count (N is
    then the number of True entries per world). Returns (W,H) float64; 0 where a world has no samples.
    nonnegative: score 0 where the centred correlation is negative (fitted emission scale < 0).
    The numerator is evaluated as (Y - mean Y) . a, the same quantity without cancellation; the
    products run in A's dtype (float32 or float64).
    """
    Y = np.asarray(Y, dtype=float)
    A = np.asarray(A)
    if Y.ndim != 2 or A.ndim != 3 or A.shape[0] != Y.shape[0] or A.shape[2] != Y.shape[1]:
        raise ValueError(f"Y {Y.shape} and A {A.shape} must be (W,N) and (W,H,N)")
    m = np.ones(Y.shape) if mask is None else np.asarray(mask, dtype=bool).astype(float)
    n = m.sum(axis=1)                                                  # (W,)
    safe_n = np.maximum(n, 1.0)
    yc = centred(Y, m)
    # batched products in A's precision (float32 for the cached coarse grid), sums back in float64
    dt = A.dtype if A.dtype in (np.float32, np.float64) else np.float64
    A = A.astype(dt, copy=False)
    num = np.matmul(A, yc.astype(dt)[:, :, None])[..., 0].astype(float)
    sa = np.matmul(A, m.astype(dt)[:, :, None])[..., 0].astype(float)
    aa = np.matmul(A * A, m.astype(dt)[:, :, None])[..., 0].astype(float)
    den = aa - sa * sa / safe_n[:, None] + eps_mle
    score = num * num / np.maximum(den, eps_mle)
    if nonnegative:
        score = np.where(num > 0.0, score, 0.0)
    return np.where(n[:, None] > 0, score, 0.0)


def by_worlds(n: int, per_world: int, score) -> np.ndarray:
    """score(b) for blocks b of the n worlds (forward.world_blocks), stacked: the predictions and
    products of a block stay in cache. Whole worlds only: numpy's matmul gives other low bits for
    another number of rows, not for another number of worlds."""
    return np.concatenate([score(b) for b in world_blocks(n, per_world)])


def _same_position(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(n,H,K) bool: a[:, h] == b[:, k] in all three coordinates, for a (n,H,3) and b (n,K,3); one
    comparison per coordinate over (n,H,K) (a reduction over a trailing axis of 3 costs 10x more)."""
    same = a[:, :, None, 0] == b[:, None, :, 0]
    for d in (1, 2):
        same &= a[:, :, None, d] == b[:, None, :, d]
    return same


class ScoreMemo:
    """Values of one search's hypotheses, reused where a candidate repeats a position evaluated in the
    previous call or earlier in the same call: the refinement stencils of the top hypotheses overlap,
    and each hill-climb stencil shares 8-18 of its 27 points with the previous one. A value is that
    of a full evaluation (each hypothesis is evaluated on its own), e.g. the predictions a(theta) over
    the window (n,H,N) of the numpy search.

    evaluate(cand (n,H,3), todo (n,H) bool) -> (n,H,...) values (where todo)."""

    def __init__(self, evaluate):
        self.evaluate = evaluate
        self.pos = None                                              # (n,K,3) last call's positions
        self.value = None                                            # (n,K,...) and their values
        self.evaluated = 0                                           # hypotheses evaluated

    def __call__(self, cand: np.ndarray) -> np.ndarray:
        n, H, _ = cand.shape
        first = _same_position(cand, cand).argmax(axis=2)                   # first equal index
        todo = first == np.arange(H)
        seen = np.zeros_like(todo)
        if self.pos is not None:
            same = _same_position(cand, self.pos)                           # (n,H,K)
            seen = todo & same.any(axis=2)                     # first occurrences evaluated before
            todo &= ~seen
        if todo.any():
            value = self.evaluate(cand, todo)
            self.evaluated += int(todo.sum())
        else:
            value = np.empty((n, H) + self.value.shape[2:], self.value.dtype)
        w, h = np.nonzero(seen)
        if w.size:
            value[w, h] = self.value[w, same[w, h].argmax(axis=1)]
        w, h = np.nonzero(first != np.arange(H))
        value[w, h] = value[w, first[w, h]]                         # duplicates take their first's
        self.pos, self.value = cand, value
        return value


class MLE:
    """Sliding-window MLE of the source position for `nworld` drones.

    Call add() every control step (the wind filter needs every sample); `mask` selects the worlds
    whose measurement enters the window (e.g. the detections, as in Algorithm 1's Phase 0).
    """

    def __init__(self, cfg: MLEConfig, plume_cfg: PlumeConfig, nworld: int = 1, bounds=None,
                 sensor_cfg: SensorConfig | None = None, forward_cfg: ForwardConfig = ForwardConfig(),
                 device: str = "cpu"):
        check_int("nworld", nworld, 1)
        self.cfg, self.nworld = cfg, int(nworld)
        self.sensor_cfg = sensor_cfg or SensorConfig()
        self.bounds = check_bounds(source_bounds(plume_cfg) if bounds is None else bounds)
        self.forward = ForwardModel(plume_cfg, forward_cfg, device)
        self._on_device = self.forward.cfg.backend == "warp"
        self.wind_filter = (DeviceFractionalWindFilter(cfg.alpha, cfg.wind_history, self.nworld, self.forward.device)
                            if self._on_device else FractionalWindFilter(cfg.alpha, cfg.wind_history, self.nworld))
        lo, hi = self.bounds[:, 0], self.bounds[:, 1]
        self.coarse_spacing = (hi - lo) / np.asarray(cfg.coarse, dtype=float)
        axes = [lo[i] + (np.arange(n) + 0.5) * self.coarse_spacing[i] for i, n in enumerate(cfg.coarse)]
        self.coarse_grid = np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, 3)   # (Hc,3)
        self.fine_spacing = self.coarse_spacing / 2.0 ** cfg.refine_levels
        W, N, Hc = self.nworld, cfg.window, len(self.coarse_grid)
        self._y = np.zeros((W, N))
        self._r = np.zeros((W, N, 3))
        self._u = np.zeros((W, N, 3))
        # the coarse grid's predictions, cached per window slot: on the forward model's device with
        # the "warp" backend (never read where a slot is empty, so resets leave it as it is)
        if self._on_device:
            self._a_coarse = self.forward.cache((W, Hc, N))
            self._grid = self.forward.vectors(self.coarse_grid)
            self._device_search = DeviceSearch(self.forward, cfg, self.coarse_grid, self.coarse_spacing,
                                               self.bounds, W)
            self._device_window = DeviceWindow(W, N, self.forward.device)
        else:
            self._a_coarse = np.zeros((W, Hc, N), dtype=np.float32)
        self._count = np.zeros(W, dtype=np.int64)                    # samples added since reset
        self._detected = np.zeros(W, dtype=np.int64)               # detections in the window
        self._dirty = np.zeros(W, dtype=np.int64)                  # samples since the last search
        self.theta = np.tile(self.bounds.mean(axis=1), (W, 1))
        self.valid = np.zeros(W, dtype=bool)

    @property
    def filtered_wind(self) -> np.ndarray:
        """The latest fractional-filtered wind (W,3) [m/s], Eq. (gl_weights)."""
        return self.wind_filter.filtered.copy()

    def reset(self, worlds=None) -> None:
        """Empty the window and the wind history of the given worlds (all if None)."""
        idx = np.arange(self.nworld) if worlds is None else np.atleast_1d(np.asarray(worlds))
        self.wind_filter.reset(idx)
        for buf in (self._y, self._r, self._u) + (() if self._on_device else (self._a_coarse,)):
            buf[idx] = 0.0
        if self._on_device:
            self._device_window.reset(idx)
        self._count[idx] = 0
        self._detected[idx] = 0
        self._dirty[idx] = 0
        self.theta[idx] = self.bounds.mean(axis=1)
        self.valid[idx] = False

    def add(self, y, r, wind, mask=None) -> None:
        """y (W,) [kg/m^3], r (W,3) [m], raw measured wind (W,3) [m/s], mask (W,) bool (None: all)."""
        y, r = np.asarray(y, dtype=float), np.asarray(r, dtype=float)
        if y.shape != (self.nworld,) or r.shape != (self.nworld, 3):
            raise ConfigError(f"y {y.shape} and r {r.shape} must be ({self.nworld},) and ({self.nworld}, 3)")
        u = self.wind_filter.update(wind)
        mask = np.ones(self.nworld, bool) if mask is None else np.asarray(mask, dtype=bool)
        ok = np.isfinite(y) & np.all(np.isfinite(r), axis=1) & np.all(np.isfinite(u), axis=1)
        idx = np.flatnonzero(mask & ok)
        if idx.size == 0:
            return
        slot = self._count[idx] % self.cfg.window
        leaving = (self._count[idx] >= self.cfg.window) & self._is_detection(self._y[idx, slot])
        self._detected[idx] += self._is_detection(y[idx]).astype(np.int64) - leaving
        self._y[idx, slot], self._r[idx, slot], self._u[idx, slot] = y[idx], r[idx], u[idx]
        if self._on_device:
            samples = self._device_window.write(idx, slot, y[idx], r[idx], u[idx])
            self.forward.predict_into(self._a_coarse, samples, self._grid)
        else:
            grid = np.broadcast_to(self.coarse_grid, (idx.size,) + self.coarse_grid.shape)
            self._a_coarse[idx, :, slot] = self.forward.predict(r[idx, None, :], u[idx], grid)[:, :, 0]
        self._count[idx] += 1
        self._dirty[idx] += 1

    def window(self, worlds=None) -> dict:
        """The window in time order (oldest first, left-aligned): 'y' (W,N), 'r' (W,N,3),
        'wind' (W,N,3) filtered winds, 'mask' (W,N) bool, 'count' (W,) filled entries; of the
        worlds (index array (n,)) only, if given."""
        N = self.cfg.window
        rows = slice(None) if worlds is None else np.asarray(worlds, dtype=np.int64).reshape(-1)
        count = self._count[rows]
        filled = np.minimum(count, N)
        order = ((count - filled)[:, None] + np.arange(N)[None, :]) % N
        take = lambda a: np.take_along_axis(a[rows], order.reshape(order.shape + (1,) * (a.ndim - 2)), axis=1)
        return {"y": take(self._y), "r": take(self._r), "wind": take(self._u),
                "mask": np.arange(N)[None, :] < filled[:, None], "count": filled}

    def newest(self, worlds, n: int) -> dict:
        """The newest min(n, window) samples of the worlds (index array (k,)) in time order, oldest
        first: 'y' (k,n), 'r' and 'wind' (k,n,3), 'mask' (k,n) bool; a world with fewer samples has
        them left-aligned and masked entries after them (those of window(), gathered directly)."""
        N = self.cfg.window
        rows, n = np.asarray(worlds, dtype=np.int64).reshape(-1), min(int(n), N)
        count = self._count[rows]
        filled = np.minimum(count, N)
        cols = np.maximum(filled - n, 0)[:, None] + np.arange(n)[None, :]      # positions in the window
        mask = cols < filled[:, None]
        slots = ((count - filled)[:, None] + np.minimum(cols, N - 1)) % N
        take = lambda a: a[rows[:, None], slots]
        return {"y": take(self._y), "r": take(self._r), "wind": take(self._u), "mask": mask}

    def newest_on_device(self, worlds, n: int) -> dict:
        """newest() as torch tensors on the forward model's device, gathered there (warp backend)."""
        if not self._on_device:
            raise ConfigError("MLE.newest_on_device needs forward.backend 'warp'")
        rows = np.asarray(worlds, dtype=np.int64).reshape(-1)
        return self._device_window.newest(rows, self._count[rows], n)

    def detections(self) -> np.ndarray:
        """Detections in each world's window, y - b > 3 sigma_e (W,) int (counted as samples enter
        and leave the ring)."""
        return self._detected.copy()

    def _is_detection(self, y: np.ndarray) -> np.ndarray:
        return y - self.sensor_cfg.bias > self.sensor_cfg.detection_threshold

    def estimate(self) -> tuple:
        """-> (theta (W,3) [m], valid (W,) bool). A world searches again once cfg.refresh_every new
        samples arrived (at once for its first valid estimate), else keeps its estimate; valid is
        False while a window holds fewer than min_detections detections (theta then stays at the
        last valid estimate, or the centre of the bounds)."""
        was_valid = self.valid
        self.valid = self.detections() >= self.cfg.min_detections
        due = (self._dirty >= self.cfg.refresh_every) | (self.valid & ~was_valid & (self._dirty > 0))
        idx = np.flatnonzero(self.valid & due)
        if idx.size:
            self.theta[idx] = self._search(idx)
            self._dirty[idx] = 0
        return self.theta.copy(), self.valid.copy()

    def _search(self, idx: np.ndarray) -> np.ndarray:
        """Coarse-to-fine maximisation of Eq. (proj_mle) for the worlds idx -> (len(idx), 3)."""
        cfg = self.cfg
        filled = np.minimum(self._count[idx], cfg.window)
        if self._on_device:                       # the whole search on the device (mle_device.py)
            window = wp.from_torch(self._device_window.search_window(idx, filled))
            return self._device_search.run(self._a_coarse, idx, window)
        mask = np.arange(cfg.window)[None, :] < filled[:, None]
        sel = slice(None) if idx.size == self.nworld else idx          # no copy when all worlds search
        Y, R, U = self._y[sel], self._r[sel], self._u[sel]
        # the host's search, by blocks of worlds that stay in cache (the same numbers)
        score = by_worlds(len(idx), self._a_coarse[0].size, lambda b: projected_correlation(
            Y[b], self._a_coarse[idx[b]], cfg.eps_mle, mask[b], cfg.nonnegative))
        k = min(cfg.refine_top, score.shape[1])
        top = np.argsort(-score, axis=1)[:, :k]
        centres = self.coarse_grid[top]                                    # (n,k,3)
        spacing = self.coarse_spacing.copy()
        lo, hi = self.bounds[:, 0], self.bounds[:, 1]
        predictions = ScoreMemo(lambda cand, todo: self._predict_where(R, U, cand, todo))   # each position once

        def evaluate(cand):
            A = predictions(cand)
            return by_worlds(len(idx), A[0].size, lambda b: projected_correlation(
                Y[b], A[b], cfg.eps_mle, mask[b], cfg.nonnegative))
        for _ in range(cfg.refine_levels):
            spacing = spacing / 2.0
            cand = np.clip(centres[:, :, None, :] + _STENCIL * spacing, lo, hi).reshape(len(idx), -1, 3)
            order = np.argsort(-evaluate(cand), axis=1)[:, :k]
            centres = np.take_along_axis(cand, order[:, :, None], axis=1)
        best = centres[:, 0]
        for _ in range(cfg.polish_steps):        # hill-climb on the fine lattice to a local maximum
            cand = np.clip(best[:, None, :] + _STENCIL * spacing, lo, hi)
            step = np.argmax(evaluate(cand), axis=1)
            if np.all(step == _CENTRE):
                break
            best = cand[np.arange(len(idx)), step]
        return best

    def _predict_where(self, R, U, cand, todo) -> np.ndarray:
        """The predictions (n,H,N) of the hypotheses cand (n,H,3) over the windows R, U (n,N,3), where
        todo (n,H) (elsewhere any numbers). Worlds go by falling todo count, in blocks of about
        forward.PAIR_BLOCK pairs, each world's todo hypotheses padded to the block's first count;
        elementwise, so the numbers of predict(R, U, cand) there."""
        count = todo.sum(axis=1)
        worlds = np.argsort(-count, kind="stable")
        order = np.argsort(~todo, axis=1, kind="stable")                 # each world's todo first
        out = np.empty(cand.shape[:2] + R.shape[1:2])
        start = 0
        while start < len(worlds) and count[worlds[start]] > 0:
            k = int(count[worlds[start]])
            ws = worlds[start:start + max(forward_model.PAIR_BLOCK // (k * out.shape[2]), 1)]
            rows = order[ws, :k]
            out[ws[:, None], rows] = self.forward.predict(R[ws], U[ws], cand[ws[:, None], rows])
            start += len(ws)
        return out
