"""The MLE's coarse-to-fine search of Eq. (proj_mle) as kernels on the forward model's device.

With ForwardConfig.backend "warp" the coarse cache lives on the device (mle.py); this module runs the
rest of the search there too, so that a search moves its window to the device and its estimates
back, and nothing in between: the coarse pass from the cached predictions, the refine_top best
hypotheses, refine_levels 3x3x3 stencils at halving spacing around them, and the hill-climb on the
fine lattice. These are the steps of the host's search (MLE._search with the numpy backend), with
three differences that change no estimate:

- the hill-climb runs its polish_steps rounds with the worlds at a local maximum masked, where the host
  stops once all worlds are there (a world at its maximum finds the same maximum again);
- on the CPU, and on a card where the candidates' lanes (forward_kernels.score_lanes threads a
  candidate) outnumber the threads it runs at once, a repeated position takes the score of its
  first occurrence in the same set of candidates, or of the previous
  hill-climb round (or, for the first round, the last stencils), and the positions to score go to a
  queue (an atomic counter) so that the threads that evaluate the window are all busy; the host's
  ScoreMemo matches against the previous set only. Where the card runs all candidates at once, every
  candidate is scored in one launch: the queue would not shorten that launch and costs three more;
- equal scores rank by index (numpy's default argsort leaves their order open).

Candidates are float64, as on the host, and scored in float32 by forward_kernels.window_score: for
the same candidates the very scores of ForwardModel.correlation.
"""
from __future__ import annotations

import numpy as np
import warp as wp

from ..warp_launch import launch
from . import forward_kernels as K

__all__ = ["DeviceSearch"]

_CENTRE = 13                                        # the stencil's (0, 0, 0), as mle._CENTRE
THREADS_PER_SM = 2048                               # resident threads per SM (sm_80, sm_90)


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
def better(a: wp.vec2d, b: wp.vec2d) -> wp.vec2d:
    """Of two (rank key, index) pairs the one that ranks first: the higher key, then the lower index
    (an index of -1 marks none)."""
    if b[1] < wp.float64(0.0):
        return a
    if a[1] < wp.float64(0.0) or b[0] > a[0] or (b[0] == a[0] and b[1] < a[1]):
        return b
    return a


@wp.kernel
def top_of_candidates(score: wp.array2d(dtype=wp.float64), cand: wp.array2d(dtype=wp.vec3d),
                      centres: wp.array2d(dtype=wp.vec3d)):
    """centres[w] = the centres.shape[1] best of world w's candidates, best first (score descending,
    then index ascending; NaN as -inf): a block of lanes a world (launch_tiled, score_lanes), each
    lane scanning every block_dim-th candidate for the best below the previous pick, the block taking
    the best of its lanes."""
    w, lane = wp.tid()
    after = wp.vec2d(wp.float64(0.0), wp.float64(-1.0))                # none picked yet
    for j in range(centres.shape[1]):
        mine = wp.vec2d(wp.float64(0.0), wp.float64(-1.0))
        for h in range(lane, score.shape[1], wp.block_dim()):
            here = wp.vec2d(rank_key(score[w, h]), wp.float64(h))
            if after[1] < wp.float64(0.0) or here[0] < after[0] or (here[0] == after[0] and here[1] > after[1]):
                mine = better(mine, here)                                  # ranks below the previous pick
        after = wp.tile_reduce(better, wp.tile(mine, preserve_type=True))[0]
        if lane == 0:
            centres[w, j] = cand[w, int(after[1])]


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
    """Eq. (proj_mle) of every candidate of the active worlds (in float32, as the host hands them to
    the kernels; a block of lanes a candidate, launch_tiled); 0 for the others, without evaluating them."""
    w, h, lane = wp.tid()
    if active[w] == 0:
        score[w, h] = wp.float64(0.0)
        return
    value = candidate_score(window, cand, w, h, eps, nonnegative, m, lane)
    if lane == 0:
        score[w, h] = value


@wp.func
def candidate_score(window: wp.array3d(dtype=float), cand: wp.array2d(dtype=wp.vec3d), w: int, h: int,
                    eps: float, nonnegative: int, m: K.PlumeParams, lane: int) -> wp.float64:
    c = cand[w, h]
    return K.window_score(window, w, wp.vec3(wp.float32(c[0]), wp.float32(c[1]), wp.float32(c[2])), eps,
                          nonnegative, m, lane)


@wp.func
def same_point(a: wp.vec3d, b: wp.vec3d) -> bool:
    return a[0] == b[0] and a[1] == b[1] and a[2] == b[2]


@wp.func
def first_same(cand: wp.array2d(dtype=wp.vec3d), w: int, h: int) -> int:
    """The first candidate of world w at the position of candidate h (h itself if none before it)."""
    for j in range(h):
        if same_point(cand[w, j], cand[w, h]):
            return j
    return h


@wp.kernel
def queue_new_points(cand: wp.array2d(dtype=wp.vec3d), active: wp.array(dtype=int),
                     known: wp.array2d(dtype=wp.vec3d), known_score: wp.array2d(dtype=wp.float64),
                     queue: wp.array(dtype=int), count: wp.array(dtype=int), score: wp.array2d(dtype=wp.float64)):
    """Each candidate of the active worlds either takes the score of the same position among the
    known ones (the previous set scored) or, at its first occurrence, joins the queue (w H + h) to be
    scored; the others score 0 (fill_repeats copies the repeats' scores after the queue is done)."""
    w, h = wp.tid()
    if active[w] == 0:
        score[w, h] = wp.float64(0.0)
        return
    c = cand[w, h]
    for j in range(known.shape[1]):
        if same_point(known[w, j], c):
            score[w, h] = known_score[w, j]
            return
    if first_same(cand, w, h) == h:
        queue[wp.atomic_add(count, 0, 1)] = w * cand.shape[1] + h


@wp.kernel
def score_queue(window: wp.array3d(dtype=float), cand: wp.array2d(dtype=wp.vec3d), queue: wp.array(dtype=int),
                count: wp.array(dtype=int), eps: float, nonnegative: int, m: K.PlumeParams,
                score: wp.array2d(dtype=wp.float64)):
    """Eq. (proj_mle) of the queued candidates (in float32, as the host hands them to the kernels; a
    block of lanes a queue slot, launch_tiled)."""
    i, lane = wp.tid()
    if i >= count[0]:
        return
    w = queue[i] / cand.shape[1]
    h = queue[i] % cand.shape[1]
    value = candidate_score(window, cand, w, h, eps, nonnegative, m, lane)
    if lane == 0:
        score[w, h] = value


@wp.kernel
def fill_repeats(cand: wp.array2d(dtype=wp.vec3d), active: wp.array(dtype=int), known: wp.array2d(dtype=wp.vec3d),
                 score: wp.array2d(dtype=wp.float64)):
    """A repeated candidate that no known position gave a score takes its first occurrence's."""
    w, h = wp.tid()
    if active[w] == 0:
        return
    for j in range(known.shape[1]):
        if same_point(known[w, j], cand[w, h]):
            return
    first = first_same(cand, w, h)
    if first < h:
        score[w, h] = score[w, first]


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
            # two sets of candidates and scores: the hill-climb's round reads the previous one's
            self.cand = [wp.empty((W, H), dtype=wp.vec3d, device=dev) for _ in range(2)]
            self.score = [wp.empty((W, H), dtype=wp.float64, device=dev) for _ in range(2)]
            self.queue = wp.empty(W * H, dtype=int, device=dev)
            self.count = wp.zeros(1, dtype=int, device=dev)
            # no known positions: one that equals none (NaN), for the refinement's stencils
            self.none_known = wp.full((W, 1), wp.vec3d(np.nan, np.nan, np.nan), dtype=wp.vec3d, device=dev)
            self.no_scores = wp.zeros((W, 1), dtype=wp.float64, device=dev)
            self.best = wp.empty((W, 1), dtype=wp.vec3d, device=dev)
            self.flags = wp.empty(W, dtype=int, device=dev)
        # scorings of more candidates than this go through the queue (module doc): all on the CPU,
        # where evaluations run one after another; on a card, those whose lanes exceed the threads it
        # holds at once
        device = wp.get_device(dev)
        self.lanes = K.score_lanes(dev)
        self.queue_above = 0 if device.is_cpu else device.sm_count * THREADS_PER_SM // self.lanes
        self._score_args = (float(cfg.eps_mle), int(bool(cfg.nonnegative)), forward.params)   # eps, nonnegative, model

    def run(self, cache: wp.array, rows: np.ndarray, window: wp.array) -> np.ndarray:
        """Estimates (n,3) float64 of the worlds rows (n,) of `cache` (the MLE's coarse predictions
        (W, Hc, N)) against their window (ForwardModel.upload_window of those n worlds)."""
        with self.forward.scope():
            return self._run(cache, rows, window)

    def _run(self, cache: wp.array, rows: np.ndarray, window: wp.array) -> np.ndarray:
        cfg, dev, n = self.cfg, self.device, len(rows)
        run = lambda kernel, dim, *args: launch(kernel, dim, args, dev)
        coarse, centres, flags = self.coarse_score[:n], self.centres[:n], self.flags[:n]
        self.forward.cached_correlation(cache, rows, window, *self._score_args[:2], out=coarse)
        top = lambda score, cand: launch(top_of_candidates, n, [score, cand, centres], dev, block_dim=self.lanes)
        top(coarse, self.grid[:n])
        flags.fill_(1)
        # the buffers' first n worlds, sliced once (a Warp slice costs more host time than a launch)
        cand, score, none_known, no_scores = self.cand[0][:n], self.score[0][:n], self.none_known[:n], self.no_scores[:n]
        spacing = self.coarse_spacing.copy()
        for _ in range(cfg.refine_levels):
            spacing = spacing / 2.0
            run(stencils, cand.shape, centres, wp.vec3d(*spacing), self.lo, self.hi, cand)
            self._score(window, cand, flags, none_known, no_scores, score)
            top(score, cand)
        best = self.best[:n]
        run(first_centre, n, centres, best)
        known, known_score = cand, score                                    # the last stencils
        rounds = [(self.cand[j][:n, :27], self.score[j][:n, :27]) for j in (1, 0)]   # one stencil a world
        step = wp.vec3d(*spacing)
        for k in range(cfg.polish_steps):
            cand, score = rounds[k % 2]
            run(stencils, cand.shape, best, step, self.lo, self.hi, cand)
            self._score(window, cand, flags, known, known_score, score)
            run(climb, n, score, cand, flags, best)
            known, known_score = cand, score
        return best.numpy().reshape(n, 3)

    def _score(self, window, cand, active, known, known_score, score) -> None:
        """score = Eq. (proj_mle) of the candidates of the active worlds (0 elsewhere); beyond
        queue_above candidates each distinct position not among the known ones is evaluated once."""
        dev, model = self.device, self._score_args
        if cand.shape[0] * cand.shape[1] <= self.queue_above:
            launch(score_candidates, cand.shape, [window, cand, active, *model, score], dev, block_dim=self.lanes)
            return
        self.count.zero_()
        launch(queue_new_points, cand.shape, [cand, active, known, known_score, self.queue, self.count, score], dev)
        launch(score_queue, cand.shape[0] * cand.shape[1], [window, cand, self.queue, self.count, *model, score], dev,
               block_dim=self.lanes)
        launch(fill_repeats, cand.shape, [cand, active, known, score], dev)


@wp.kernel
def first_centre(centres: wp.array2d(dtype=wp.vec3d), best: wp.array2d(dtype=wp.vec3d)):
    """best[w, 0] = centres[w, 0], where the hill-climb starts."""
    w = wp.tid()
    best[w, 0] = centres[w, 0]
