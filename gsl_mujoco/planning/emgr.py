"""Empirical observability Gramians and the EMGR planner (paper Sec. III-B), batched over worlds.

``conc_fn(points (W, P, 3), thetas (W, H, 3)) -> (W, H, P)`` is the concentration model C(r; theta)
of Eq. (puff_conc_final) for H source hypotheses per world; onboard it is the forward model with the
measured wind bound in (ForwardModel.predict). Each sensitivity is one call of it.

Gramians are symmetric positive semi-definite, so their singular values are their eigenvalues
(clipped at 0 against round-off).
"""
from __future__ import annotations

import numpy as np

from ..config import EMGRConfig
from ..config._validate import check_array

__all__ = ["sensitivity", "planning_sensitivity", "local_gramian", "singular_values",
           "candidate_directions", "ObservabilityGramian", "EMGRPlanner"]

_BASIS = np.eye(3)


def _vectors(name: str, x, nworld: int | None = None) -> np.ndarray:
    """x as float64 (W, 3), finite; else a ConfigError (a ValueError) naming the argument."""
    return check_array(name, x, (nworld, 3))


def sensitivity(conc_fn, r, theta, eps: float) -> np.ndarray:
    """phi (W, 3) of Eq. (emgr_phi): phi_i = C(r; theta + eps e_i) - C(r; theta - eps e_i), the six
    hypotheses in one call of conc_fn."""
    r = _vectors("r", r)
    theta = _vectors("theta", theta, r.shape[0])
    c = np.asarray(conc_fn(r[:, None, :], theta[:, None, :] + _offsets(eps)), dtype=float)[:, :, 0]   # (W, 6)
    return c[:, :3] - c[:, 3:]


def planning_sensitivity(conc_fn, points, theta, eps: float) -> np.ndarray:
    """psi (W, M, 3) of Eq. (planner_phi) at M sensor positions per world:
    psi_i = C(r + eps e_i; theta) - C(r - eps e_i; theta), in one call of conc_fn."""
    points = np.asarray(points, dtype=float)
    if points.ndim != 3 or points.shape[2] != 3:
        raise ValueError(f"points has shape {points.shape}, expected (W, M, 3)")
    nw, m = points.shape[:2]
    theta = _vectors("theta", theta, nw)
    probes = (points[:, :, None, :] + _offsets(eps)).reshape(nw, 6 * m, 3)
    c = np.asarray(conc_fn(probes, theta[:, None, :]), dtype=float).reshape(nw, m, 6)
    return c[..., :3] - c[..., 3:]


def _offsets(eps: float) -> np.ndarray:
    """(6, 3): +eps e_i for i = 0, 1, 2, then -eps e_i."""
    return eps * np.concatenate([_BASIS, -_BASIS])


def local_gramian(phi, eps: float) -> np.ndarray:
    """W_local = phi phi^T / (4 eps^2) of Eq. (W_accum); phi (..., 3) -> (..., 3, 3)."""
    phi = np.asarray(phi, dtype=float)
    return phi[..., :, None] * phi[..., None, :] / (4.0 * eps * eps)


def singular_values(gramian) -> np.ndarray:
    """Singular values (..., 3), ascending, of symmetric PSD matrices (..., 3, 3)."""
    return np.maximum(np.linalg.eigvalsh(gramian), 0.0)


def candidate_directions(n_azimuth: int, elevation_deg: float) -> np.ndarray:
    """Unit vectors (3 n_azimuth + 2, 3): rings at elevation -e, 0, +e, then straight up and down."""
    az = 2.0 * np.pi * np.arange(n_azimuth) / n_azimuth
    rings = []
    for el in np.deg2rad([-elevation_deg, 0.0, elevation_deg]):
        rings.append(np.stack([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az),
                               np.full(n_azimuth, np.sin(el))], axis=1))
    return np.concatenate(rings + [np.array([[0.0, 0.0, 1.0], [0.0, 0.0, -1.0]])])


class ObservabilityGramian:
    """The observability Gramian W_k of Eq. (W_accum) and the cumulative W^c_k of the stopping rule.

    W_k = gamma_w W_{k-1} + W_local_k (forgetting), W^c_k = W^c_{k-1} + W_local_k (no forgetting),
    W_0 = W^c_0 = 0, with W_local from phi of Eq. (emgr_phi) at the drone position and theta_hat.
    """

    def __init__(self, cfg: EMGRConfig = EMGRConfig(), nworld: int = 1):
        self.cfg = cfg
        self.nworld = int(nworld)
        self.W = np.zeros((self.nworld, 3, 3))        # forgetting Gramian W_k
        self.Wc = np.zeros((self.nworld, 3, 3))       # cumulative Gramian W^c_k
        self.local = np.zeros((self.nworld, 3, 3))    # last W_local_k

    def reset(self, worlds=None) -> None:
        """Zero the Gramians of the given worlds (index array or bool mask; None: all)."""
        sel = slice(None) if worlds is None else worlds
        self.W[sel] = 0.0
        self.Wc[sel] = 0.0
        self.local[sel] = 0.0

    def update(self, conc_fn, r, theta_hat, worlds=None) -> np.ndarray:
        """One step of Eq. (W_accum) in the given worlds (index array (n,); None: all) at positions
        r (n, 3) about theta_hat (n, 3), conc_fn over those n worlds; the other worlds are left
        untouched (no decay, no accumulation). Returns a copy of W_k (W, 3, 3)."""
        rows = np.arange(self.nworld) if worlds is None else np.asarray(worlds, dtype=np.int64).reshape(-1)
        r = _vectors("r", r, rows.size)
        theta_hat = _vectors("theta_hat", theta_hat, rows.size)
        if rows.size:
            loc = local_gramian(sensitivity(conc_fn, r, theta_hat, self.cfg.eps), self.cfg.eps)
            self.W[rows] = self.cfg.gamma_w * self.W[rows] + loc
            self.Wc[rows] += loc
            self.local[rows] = loc
        return self.W.copy()

    @property
    def unobservability_index(self) -> np.ndarray:
        """1 / sigma_min(W_k) (W,), with sigma_min floored at eps_W (so at most 1 / eps_W)."""
        return 1.0 / np.maximum(singular_values(self.W)[:, 0], self.cfg.eps_w)

    @property
    def inverse_trace(self) -> np.ndarray:
        """zeta_k^{-1} = 1 / (tr W_k + eps_W) (W,)."""
        return 1.0 / (np.trace(self.W, axis1=1, axis2=2) + self.cfg.eps_w)

    @property
    def cumulative_max_singular(self) -> np.ndarray:
        """sigma_max(W^c_k) (W,), the statistic of the stopping rule (Sec. IV-F)."""
        return singular_values(self.Wc)[:, -1]


class EMGRPlanner:
    """The deterministic EMGR planner of Eq. (planner_phi).

    Candidates: the drone position plus ``cfg.step_radius`` along each of ``candidate_directions``,
    clipped to the domain and the flight band. Each candidate j gets the planning Gramian
    Psi_j = psi_j psi_j^T / (4 eps^2) and is scored by the unobservability index of
    A_j = gamma_w W_k + Psi_j, the Gramian the drone would hold after measuring there.

    Why A_j and not Psi_j alone: Psi_j has rank 1, so sigma_min(Psi_j) = 0 for every candidate and the
    paper's "local Gramian" criterion cannot rank them. For a translation-invariant plume C(r - theta),
    psi = -phi, so A_j is exactly the next W_{k+1} of Eq. (W_accum); maximising its sigma_min is the
    E-optimal greedy step and steers toward the direction of theta that is worst observed so far.
    Without a Gramian (``gramian=None``) A_j = Psi_j.

    Ties: sigma_min is floored at eps_W, so while no candidate can make the weakest direction observable
    (e.g. W_k of rank < 2) all indices equal 1 / eps_W; the tie goes to the candidate with the largest
    tr Psi_j (most information), then the first such. Degenerate case: if every tr Psi_j <= eps_W (no
    sensitivity anywhere, e.g. far from the plume of theta_hat) the planner flies straight toward
    theta_hat (clipped to the flight band), at most v_max.
    """

    def __init__(self, cfg: EMGRConfig = EMGRConfig(), domain=(256.0, 128.0, 128.0), flight_band=(4.0, 60.0)):
        self.cfg = cfg
        self.directions = candidate_directions(cfg.n_azimuth, cfg.elevation_deg)
        self.lo = np.array([0.0, 0.0, float(flight_band[0])])
        self.hi = np.array([float(domain[0]), float(domain[1]), float(flight_band[1])])
        if not np.all(self.hi > self.lo):
            raise ValueError(f"domain = {tuple(domain)} and flight_band = {tuple(flight_band)} leave no room "
                             "to fly; need domain > 0 and flight_band[0] < flight_band[1] <= domain[2]")
        # logging, set by velocity(): chosen candidate, all indices, the minimum, fallback worlds
        self.choice = self.index = self.min_index = self.fallback = None

    def candidates(self, r) -> np.ndarray:
        """Candidate positions (W, M, 3) one planning step ahead, clipped to the domain and flight band."""
        r = _vectors("r", r)
        pts = r[:, None, :] + self.cfg.step_radius * self.directions
        return np.clip(pts, self.lo, self.hi)

    def velocity(self, conc_fn, r, theta_hat, gramian=None) -> np.ndarray:
        """v_emgr (W, 3), |v| <= v_max, toward the candidate minimising sigma_min^{-1}(gamma_w W + Psi_j).

        gramian: the current observability Gramian W_k (W, 3, 3) (e.g. ObservabilityGramian.W) or None.
        """
        cfg = self.cfg
        r = _vectors("r", r)
        theta_hat = _vectors("theta_hat", theta_hat, r.shape[0])
        cand = self.candidates(r)
        psi_gram = local_gramian(planning_sensitivity(conc_fn, cand, theta_hat, cfg.plan_eps), cfg.plan_eps)
        a = psi_gram
        if gramian is not None:
            g = np.asarray(gramian, dtype=float)
            if g.shape != (r.shape[0], 3, 3):
                raise ValueError(f"gramian has shape {g.shape}, expected ({r.shape[0]}, 3, 3)")
            a = cfg.gamma_w * g[:, None] + psi_gram
        index = 1.0 / np.maximum(singular_values(a)[..., 0], cfg.eps_w)              # (W, M)
        info = np.trace(psi_gram, axis1=2, axis2=3)                                  # (W, M)
        best = index.min(axis=1)
        choice = np.argmax(np.where(index == best[:, None], info, -np.inf), axis=1)
        rows = np.arange(r.shape[0])
        v = (cand[rows, choice] - r) / (cfg.lookahead * cfg.dt)
        fallback = info.max(axis=1) <= cfg.eps_w
        v_home = (np.clip(theta_hat, self.lo, self.hi) - r) / cfg.dt
        v = np.where(fallback[:, None], v_home, v)
        speed = np.linalg.norm(v, axis=1, keepdims=True)
        v = v * np.minimum(1.0, cfg.v_max / np.maximum(speed, 1e-300))
        self.choice, self.index, self.min_index, self.fallback = choice, index, best, fallback
        return v
