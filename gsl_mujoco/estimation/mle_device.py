"""The MLE's coarse-to-fine search of Eq. (proj_mle) as kernels on the forward model's device.

With ForwardConfig.backend "warp" the coarse cache lives on the device (mle.py); this module runs the
rest of the search there too, so that a search moves its window to the device and its estimates
back, and nothing in between: the coarse pass from the cached predictions, the refine_top best
hypotheses, refine_levels 3x3x3 stencils at halving spacing around them, and the hill-climb on the
fine lattice. These are the steps of the host's search (MLE._search with the numpy backend), with
three differences that change no estimate:

- the hill-climb runs its polish_steps rounds with the worlds at a local maximum masked, where the host
  stops once all worlds are there (a world at its maximum finds the same maximum again);
- every candidate is scored, repeated positions too (the host's ScoreMemo skips them: on a GPU scoring
  is cheaper than matching);
- equal scores rank by index (numpy's default argsort leaves their order open).

Candidates are float64, as on the host, and scored in float32 by forward_kernels.window_score: for
the same candidates the very scores of ForwardModel.correlation.
"""
from __future__ import annotations

import numpy as np
import warp as wp

from . import forward_kernels as K

__all__ = ["DeviceSearch"]

_CENTRE = 13                                        # the stencil's (0, 0, 0), as mle._CENTRE


@wp.func
def stencil_point(centre: wp.vec3d, s: int, spacing: wp.vec3d, lo: wp.vec3d, hi: wp.vec3d) -> wp.vec3d:
    """Point s (0..26) of the 3x3x3 stencil around centre, clipped to [lo, hi]: mle._STENCIL's order
    (s = 9 i + 3 j + k, offsets i - 1, j - 1, k - 1) and np.clip(centre + offset * spacing, lo, hi)."""
    off = wp.vec3d(wp.float64(s / 9 - 1), wp.float64((s / 3) % 3 - 1), wp.float64(s % 3 - 1))
    p = wp.vec3d()
    for d in range(3):
        p[d] = wp.min(wp.max(centre[d] + off[d] * spacing[d], lo[d]), hi[d])
    return p


@wp.func
def rank_key(x: wp.float64) -> wp.float64:
    """A score as it ranks: NaN as -inf (numpy's argsort of -score puts NaN last)."""
    if wp.isnan(x):
        return wp.float64(-wp.inf)
    return x


@wp.func
def next_best(score: wp.array2d(dtype=wp.float64), w: int, after_key: wp.float64, after: int) -> int:
    """The best hypothesis of world w that ranks below hypothesis `after` (key after_key; after < 0: the
    best of all), by score descending, then index ascending."""
    pick = int(-1)
    pick_key = wp.float64(0.0)
    for h in range(score.shape[1]):
        key = rank_key(score[w, h])
        if after < 0 or key < after_key or (key == after_key and h > after):
            if pick < 0 or key > pick_key:
                pick = h
                pick_key = key
    return pick


@wp.kernel
def top_of_candidates(score: wp.array2d(dtype=wp.float64), cand: wp.array2d(dtype=wp.vec3d),
                      centres: wp.array2d(dtype=wp.vec3d)):
    """centres[w] = the centres.shape[1] best of world w's candidates, best first."""
    w = wp.tid()
    h = int(-1)
    key = wp.float64(0.0)
    for j in range(centres.shape[1]):
        h = next_best(score, w, key, h)
        key = rank_key(score[w, h])
        centres[w, j] = cand[w, h]


@wp.kernel
def stencils(centres: wp.array2d(dtype=wp.vec3d), spacing: wp.vec3d, lo: wp.vec3d, hi: wp.vec3d,
             cand: wp.array2d(dtype=wp.vec3d)):
    """cand[w, 27 j + s] = stencil point s around centre j of world w."""
    w, c = wp.tid()
    cand[w, c] = stencil_point(centres[w, c / 27], c % 27, spacing, lo, hi)


@wp.kernel
def score_candidates(window: wp.array3d(dtype=float), cand: wp.array2d(dtype=wp.vec3d),
                     active: wp.array(dtype=int), eps: float, nonnegative: int, m: K.PlumeParams,
                     score: wp.array2d(dtype=wp.float64)):
    """Eq. (proj_mle) of the candidates (in float32, as the host hands them to the kernels) of the
    active worlds; 0 for the others, without evaluating them."""
    w, h = wp.tid()
    if active[w] == 0:
        score[w, h] = wp.float64(0.0)
        return
    c = cand[w, h]
    theta = wp.vec3(wp.float32(c[0]), wp.float32(c[1]), wp.float32(c[2]))
    score[w, h] = K.window_score(window, w, theta, eps, nonnegative, m)


@wp.kernel
def climb(score: wp.array2d(dtype=wp.float64), cand: wp.array2d(dtype=wp.vec3d), moving: wp.array(dtype=int),
          best: wp.array2d(dtype=wp.vec3d)):
    """One hill-climb move of each moving world to its best stencil point (np.argmax: the first
    maximum, or the first NaN); a world whose best is the centre stops moving."""
    w = wp.tid()
    if moving[w] == 0:
        return
    step = int(0)
    top = score[w, 0]
    for s in range(score.shape[1]):
        x = score[w, s]
        if wp.isnan(x):
            step = s
            break
        if x > top:
            step = s
            top = x
    if step == _CENTRE:
        moving[w] = 0
    else:
        best[w, 0] = cand[w, step]


class DeviceSearch:
    """MLE._search for the "warp" backend: `run` scores the coarse cache of the searching worlds and
    climbs to their estimates with kernels on the forward model's device (buffers for up to nworld
    searching worlds are kept there)."""

    def __init__(self, forward, cfg, coarse_grid: np.ndarray, coarse_spacing: np.ndarray, bounds: np.ndarray,
                 nworld: int):
        self.forward, self.cfg, self.device = forward, cfg, forward.device
        self.k = min(cfg.refine_top, len(coarse_grid))
        self.coarse_spacing = np.asarray(coarse_spacing, dtype=np.float64)
        self.lo, self.hi = (wp.vec3d(*np.asarray(b, dtype=np.float64)) for b in (bounds[:, 0], bounds[:, 1]))
        dev, W, H = self.device, int(nworld), 27 * self.k
        grid = np.broadcast_to(np.asarray(coarse_grid, dtype=np.float64), (W,) + np.shape(coarse_grid))
        with forward.scope():              # the coarse grid as every world's candidates (48 kB a world)
            self.grid = wp.array(np.ascontiguousarray(grid), dtype=wp.vec3d, device=dev)
            self.coarse_score = wp.empty((W, len(coarse_grid)), dtype=wp.float64, device=dev)
            self.centres = wp.empty((W, self.k), dtype=wp.vec3d, device=dev)
            self.cand = wp.empty((W, H), dtype=wp.vec3d, device=dev)
            self.score = wp.empty((W, H), dtype=wp.float64, device=dev)
            self.best = wp.empty((W, 1), dtype=wp.vec3d, device=dev)
            self.flags = wp.empty(W, dtype=int, device=dev)

    def run(self, cache: wp.array, rows: np.ndarray, window: wp.array) -> np.ndarray:
        """Estimates (n,3) float64 of the worlds rows (n,) of `cache` (the MLE's coarse predictions
        (W, Hc, N)) against their window (ForwardModel.upload_window of those n worlds)."""
        with self.forward.scope():
            return self._run(cache, rows, window)

    def _run(self, cache: wp.array, rows: np.ndarray, window: wp.array) -> np.ndarray:
        cfg, dev, n = self.cfg, self.device, len(rows)
        eps, nonneg, m = float(cfg.eps_mle), int(bool(cfg.nonnegative)), self.forward.params
        launch = lambda kernel, dim, *args: wp.launch(kernel, dim=dim, inputs=list(args), device=dev)
        coarse, centres, flags = self.coarse_score[:n], self.centres[:n], self.flags[:n]
        self.forward.cached_correlation(cache, rows, window, eps, nonneg, out=coarse)
        launch(top_of_candidates, n, coarse, self.grid[:n], centres)
        flags.fill_(1)
        spacing = self.coarse_spacing.copy()
        for _ in range(cfg.refine_levels):
            spacing = spacing / 2.0
            cand, score = self.cand[:n], self.score[:n]
            launch(stencils, cand.shape, centres, wp.vec3d(*spacing), self.lo, self.hi, cand)
            launch(score_candidates, cand.shape, window, cand, flags, eps, nonneg, m, score)
            launch(top_of_candidates, n, score, cand, centres)
        best = self.best[:n]
        launch(first_centre, n, centres, best)
        cand, score = self.cand[:n, :27], self.score[:n, :27]
        for _ in range(cfg.polish_steps):
            launch(stencils, cand.shape, best, wp.vec3d(*spacing), self.lo, self.hi, cand)
            launch(score_candidates, cand.shape, window, cand, flags, eps, nonneg, m, score)
            launch(climb, n, score, cand, flags, best)
        return best.numpy().reshape(n, 3)


@wp.kernel
def first_centre(centres: wp.array2d(dtype=wp.vec3d), best: wp.array2d(dtype=wp.vec3d)):
    """best[w, 0] = centres[w, 0], where the hill-climb starts."""
    w = wp.tid()
    best[w, 0] = centres[w, 0]
