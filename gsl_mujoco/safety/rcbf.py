"""The robust CBF safety filter of Eq. (rcbf_qp), one warm-started ProxSuite dense QP per world.

Per world the variables are x = (u_S, eps_s) in R^4 and the QP is

    min 1/2 |u_S|^2 + M eps_s
    s.t. grad_i^T u_S + eps_s >= -gamma_b h_eff_i + |grad_i| d_max - grad_i^T u_blend   (valid i)
         eps_s >= 0
         -v_max - u_blend <= u_S <= v_max - u_blend                  (speed box, cfg.speed_box)

with u_safe = u_blend + u_S. Safety has priority over the speed bound: a world whose box-limited
solution needs slack (eps_s > slack_tol) is solved again without the box, i.e. by Eq. (rcbf_qp)
alone. Fast path (exact, not an approximation): when u_S = 0, eps_s = 0 satisfies every row it is
the minimiser (the objective is >= 0 and is 0 only there), so that world skips the solver.
"""
from __future__ import annotations

import numpy as np
import proxsuite

from ..config import RCBFConfig
from ..config._validate import check_array
from .barriers import check_obstacle_values, check_shapes, margins, num_barriers
from .barriers_native import filter_pass

__all__ = ["RCBF", "barrier_lower_bounds", "closed_form_single", "qp_rows"]

_dense = proxsuite.proxqp.dense
_SOLVED = proxsuite.proxqp.PROXQP_SOLVED
_GUESS_WARM = proxsuite.proxqp.InitialGuess.WARM_START_WITH_PREVIOUS_RESULT
_GUESS_COLD = proxsuite.proxqp.InitialGuess.EQUALITY_CONSTRAINED_INITIAL_GUESS


def closed_form_single(u_blend, grad, rhs):
    """Eq. (rcbf_qp) with one constraint grad^T (u_blend + u_S) >= rhs and no slack, the projection
    u_S = max(0, rhs - grad^T u_blend) / |grad|^2 grad. Leading axes broadcast; returns (..., 3)."""
    u_blend, grad = np.asarray(u_blend, float), np.asarray(grad, float)
    gap = np.maximum(0.0, np.asarray(rhs, float) - np.einsum("...j,...j->...", grad, u_blend))
    return (gap / np.einsum("...j,...j->...", grad, grad))[..., None] * grad


def barrier_lower_bounds(u_blend, h, grad, valid, num_obstacles: int, cfg: RCBFConfig) -> np.ndarray:
    """The barrier rows' lower bounds (W,M) of Eq. (rcbf_qp) on grad^T u_S + eps_s:
    -gamma_b h_eff + |grad| d_max - grad^T u_blend where valid, -inf elsewhere."""
    h_eff = h - margins(num_obstacles, cfg)
    rhs = -cfg.gamma_b * h_eff + np.linalg.norm(grad, axis=-1) * cfg.d_max
    # grad^T u_blend summed left to right, as barriers_native does (einsum's order varies)
    along = (grad[..., 0] * u_blend[:, None, 0] + grad[..., 1] * u_blend[:, None, 1]) + grad[..., 2] * u_blend[:, None, 2]
    return np.where(valid, rhs - along, -np.inf)


def qp_rows(u_blend, h, grad, valid, num_obstacles: int, cfg: RCBFConfig, speed_box: bool = True, lower=None):
    """Rows l <= C x <= u of Eq. (rcbf_qp) for x = (u_S, eps_s), batched over worlds.

    h, grad, valid as returned by ``barriers``. Returns C (W, M+4, 4), l, u (W, M+4): M barrier
    rows grad^T u_S + eps_s >= -gamma_b h_eff + |grad| d_max - grad^T u_blend (invalid ones free),
    the row eps_s >= 0, and three speed rows |u_blend + u_S|_inf <= v_max (free unless speed_box).
    lower: the barrier rows' lower bounds if already known (barrier_lower_bounds' values).
    """
    w, m = h.shape
    C = np.zeros((w, m + 4, 4))
    lo = np.full((w, m + 4), -np.inf)
    hi = np.full((w, m + 4), np.inf)
    C[:, :m, :3] = grad
    C[:, :m + 1, 3] = 1.0
    lo[:, :m] = barrier_lower_bounds(u_blend, h, grad, valid, num_obstacles, cfg) if lower is None else lower
    lo[:, m] = 0.0
    C[:, m + 1:, :3] = np.eye(3)
    if speed_box:
        lo[:, m + 1:] = -cfg.v_max - u_blend
        hi[:, m + 1:] = cfg.v_max - u_blend
    return C, lo, hi


class RCBF:
    """Batched safety filter of Eq. (rcbf_qp): ``filter(u_blend, r, obstacles, counts)``.

    Keeps one ProxSuite dense QP per world and warm-starts each from its own previous result
    (restarting the penalty at ``cfg.warm_mu_in``). ``cfg.backend``: 'serial' solves the worlds
    one by one (PrimalDualLDLT QPs), 'parallel' with ``proxsuite.proxqp.dense.solve_in_parallel``
    over a ``BatchQP`` (OpenMP threads; worth it only on many cores).
    """

    def __init__(self, cfg: RCBFConfig = RCBFConfig(), nworld: int = 1):
        if isinstance(nworld, bool) or int(nworld) != nworld or nworld < 1:
            raise ValueError(f"nworld = {nworld!r} must be an integer >= 1")
        self.cfg = cfg
        self.nworld = int(nworld)
        self.num_barriers = num_barriers(cfg.max_obstacles, cfg)
        self.parallel = cfg.backend == "parallel"
        self._n_in = self.num_barriers + 4
        self._H = np.diag([1.0, 1.0, 1.0, 0.0])
        self._g = np.array([0.0, 0.0, 0.0, cfg.slack_weight])
        self._mu_in = cfg.warm_mu_in if cfg.warm_start else None   # None: ProxSuite's cold default
        if self.parallel:
            # solve_in_parallel needs the QPs inside a BatchQP (built in place, ProxSuite picks the
            # dense backend); a VectorQP would hand back copies that cannot be updated.
            self._batch = _dense.BatchQP(self.nworld)
            self._qps = [self._setup(self._batch.init_qp_in_place(4, 0, self._n_in)) for _ in range(self.nworld)]
        else:
            self._qps = [self._setup(_dense.QP(4, 0, self._n_in, False, _dense.HessianType.Dense,
                                               _dense.DenseBackend.PrimalDualLDLT)) for _ in range(self.nworld)]

    def _setup(self, qp):
        """Settings, and a typical problem (unit gradients) for the QP's preconditioner."""
        cfg = self.cfg
        qp.settings.eps_abs = cfg.eps_abs
        qp.settings.eps_rel = 0.0
        # The duality gap is checked too: without it a warm-started solve may stop on small primal
        # and dual residuals with a multiplier on a row that is not active (an error ~1e-5 m/s).
        qp.settings.check_duality_gap = True
        qp.settings.eps_duality_gap_abs = cfg.eps_abs
        qp.settings.eps_duality_gap_rel = 0.0
        qp.settings.max_iter = cfg.max_iter
        # The slack makes every problem feasible and the objective is >= 0: an infeasibility
        # certificate can only be a false alarm (PrimalLDLT raised one at M = 1e4), so none is sought.
        qp.settings.eps_primal_inf = 0.0
        qp.settings.eps_dual_inf = 0.0
        qp.settings.verbose = False
        qp.settings.initial_guess = _GUESS_WARM if cfg.warm_start else _GUESS_COLD
        m = self.num_barriers
        grad = np.tile(np.full(3, 1.0 / np.sqrt(3.0)), (1, m, 1))
        C, lo, hi = qp_rows(np.zeros((1, 3)), np.full((1, m), 1.0), grad, np.ones((1, m), bool),
                            cfg.max_obstacles, cfg, cfg.speed_box)
        qp.init(self._H, self._g, None, None, C[0], lo[0], hi[0])
        qp.solve()
        return qp

    def filter(self, u_blend, r, obstacles, counts):
        """u_safe (W,3) = u_blend + u_S of Eq. (rcbf_qp), and an info dict of (W,) numpy arrays.

        info: 'active' (|u_S| > active_tol), 'correction' |u_S| [m/s], 'min_barrier' (smallest
        raw obstacle distance h, without delta_s, as Table II's min h(r); inf without obstacles),
        'min_band' (smallest raw floor/ceiling/wall barrier [m]), 'slack' eps_s [m/s],
        'box_dropped' (speed box released for safety), 'iterations' (ProxSuite; 0 on the fast path).
        """
        cfg, w = self.cfg, self.nworld
        r, obstacles, counts = check_shapes(r, obstacles, counts, w, cfg.max_obstacles)
        u_blend = check_array("u_blend", u_blend, (w, 3))
        if obstacles.shape[1] < cfg.max_obstacles:   # unused slots are masked by counts
            padded = np.zeros((w, cfg.max_obstacles, 4))
            padded[:, :obstacles.shape[1]] = obstacles
            obstacles = padded
        # barriers.barrier_values, the barrier rows' lower bounds and the fast-path test in one native
        # pass (barriers_native). Fast path: x = 0 is feasible, hence optimal (exact): every barrier
        # row's lower bound is <= 0 (eps_s >= 0 is met) and, with the speed box, |u_blend|_inf <= v_max.
        # Only the other worlds' rows are built and solved.
        cells = filter_pass(np.ascontiguousarray(r), np.ascontiguousarray(u_blend), np.ascontiguousarray(obstacles),
                            np.ascontiguousarray(counts), self.num_barriers, cfg)
        if cells["flags"].any():
            check_obstacle_values(obstacles, counts)          # raises, naming what is wrong
        h, grad, valid = cells["h"], cells["grad"], cells["valid"]
        need = np.flatnonzero(cells["outside"])
        x = np.zeros((w, 4))
        iters = np.zeros(w, dtype=np.int64)
        box_dropped = np.zeros(w, dtype=bool)
        if need.size:
            C, lo, hi = qp_rows(u_blend[need], h[need], grad[need], valid[need], cfg.max_obstacles, cfg,
                                cfg.speed_box, lower=cells["lower"][need])
            for j, i in enumerate(need):
                self._qps[i].update(C=C[j], l=lo[j], u=hi[j], mu_in=self._mu_in)
            self._solve(need, x, iters)
            relaxed = np.flatnonzero(x[need, 3] > cfg.slack_tol) if cfg.speed_box else need[:0]
            if relaxed.size:
                # Safety over speed: solve those worlds again without the speed box.
                m = self.num_barriers
                for j in relaxed:
                    lo[j, m + 1:], hi[j, m + 1:] = -np.inf, np.inf
                    self._qps[need[j]].update(l=lo[j], u=hi[j], mu_in=self._mu_in)
                self._solve(need[relaxed], x, iters, parallel=False)   # rare: one by one
                box_dropped[need[relaxed]] = True

        u_s = x[:, :3]
        correction = np.linalg.norm(u_s, axis=1)
        info = {
            "active": correction > cfg.active_tol,
            "correction": correction,
            "min_barrier": cells["min_barrier"],
            "min_band": cells["min_band"],
            "slack": np.maximum(x[:, 3], 0.0),
            "box_dropped": box_dropped,
            "iterations": iters,
        }
        return u_blend + u_s, info

    def _solve(self, idx, x, iters, parallel: bool = True):
        """Solve the QPs of worlds ``idx`` (already updated); write x and add iteration counts."""
        if parallel and self.parallel and idx.size > 1:
            # Solves every QP of the batch; those not in idx re-solve their last problem from its
            # own solution (no iteration), which leaves their warm start intact.
            _dense.solve_in_parallel(self._batch, self.cfg.num_threads or None)
        else:
            for i in idx:
                self._qps[i].solve()
        for i in idx:
            res = self._qps[i].results
            if res.info.status != _SOLVED:
                res = self._cold_retry(i)
            x[i] = res.x
            iters[i] += res.info.iter

    def _cold_retry(self, i: int):
        """Solve world i again from the equality-constrained guess; raise if it still fails."""
        qp = self._qps[i]
        status = qp.results.info.status
        qp.settings.initial_guess = _GUESS_COLD
        qp.solve()
        qp.settings.initial_guess = _GUESS_WARM if self.cfg.warm_start else _GUESS_COLD
        if qp.results.info.status != _SOLVED:
            raise RuntimeError(f"RCBF QP of world {i} not solved ({status}, then "
                               f"{qp.results.info.status} from a cold start)")
        return qp.results
