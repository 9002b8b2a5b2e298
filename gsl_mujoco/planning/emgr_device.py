"""The EMGR planner of Eq. (planner_phi) on the forward model's device ("warp" backend).

EMGRPlanner.velocity (emgr.py) step for step: the candidates and their probes in one Warp kernel
(probe_points), the probes' concentrations in one forward call (ForwardModel.predict_on_device), and
then one Warp kernel, a thread per drone (choose): the planning sensitivities psi of Eq. (planner_phi), the
Gramians A_j = gamma_w W_k + psi_j psi_j^T / (4 eps^2), their smallest eigenvalues (sym3.py, Jacobi
where the host planner calls LAPACK), and the choice with its ties and fallback; the drones'
velocities are what comes back. For the same inputs the velocities are the host planner's up to
float64 round-off of the eigenvalues (so a near-tie of two candidates may fall the other way).
"""
from __future__ import annotations

import numpy as np
import torch
import warp as wp

from ..warp_launch import launch
from ..warp_util import init_warp, torch_stream, upload
from .emgr import EMGRPlanner, _offsets, _vectors
from .sym3 import smallest_eigenvalue

__all__ = ["DeviceEMGRPlanner"]

init_warp()
wp.set_module_options({"enable_backward": False})


@wp.func
def _vec(a: wp.array2d(dtype=wp.float64), w: int, start: int) -> wp.vec3d:
    return wp.vec3d(a[w, start], a[w, start + 1], a[w, start + 2])


@wp.kernel
def probe_points(packed: wp.array2d(dtype=wp.float64), steps: wp.array(dtype=wp.vec3d),
                 offsets: wp.array(dtype=wp.vec3d), lo: wp.vec3d, hi: wp.vec3d, cand: wp.array2d(dtype=wp.vec3d),
                 probes: wp.array2d(dtype=wp.vec3d)):
    """Candidate j of drone w, r + steps[j] clipped to [lo, hi] (packed[w] = (r, ...)), and its six
    probes, the candidate plus each offset (+eps e_i, then -eps e_i)."""
    w, j = wp.tid()
    x = wp.max(wp.min(_vec(packed, w, 0) + steps[j], hi), lo)
    cand[w, j] = x
    for k in range(6):
        probes[w, 6 * j + k] = x + offsets[k]


@wp.kernel
def choose(c: wp.array3d(dtype=wp.float64), cand: wp.array2d(dtype=wp.vec3d), packed: wp.array2d(dtype=wp.float64),
           has_gramian: int, denom: wp.float64, gamma_w: wp.float64, eps_w: wp.float64, step_time: wp.float64,
           dt: wp.float64, v_max: wp.float64, lo: wp.vec3d, hi: wp.vec3d, index: wp.array2d(dtype=wp.float64),
           choice: wp.array(dtype=wp.int64), min_index: wp.array(dtype=wp.float64),
           fallback: wp.array(dtype=wp.bool), v: wp.array2d(dtype=wp.float64)):
    """EMGRPlanner.velocity's choice for drone w: c (n, M, 6) the concentrations at each candidate's
    probes (+eps e_i, then -eps e_i), cand (n, M) (probe_points'), packed[w] = (r, theta_hat[, W_k
    row-major])."""
    w = wp.tid()
    g = wp.mat33d()
    if has_gramian != 0:
        for a in range(3):
            for b in range(3):
                g[a, b] = gamma_w * packed[w, 6 + 3 * a + b]
    best = wp.float64(wp.inf)
    for j in range(c.shape[1]):
        psi = wp.vec3d(c[w, j, 0] - c[w, j, 3], c[w, j, 1] - c[w, j, 4], c[w, j, 2] - c[w, j, 5])
        m = wp.mat33d()
        for a in range(3):
            for b in range(3):
                m[a, b] = g[a, b] + psi[a] * psi[b] / denom
        index[w, j] = wp.float64(1.0) / wp.max(wp.max(smallest_eigenvalue(m), wp.float64(0.0)), eps_w)
        best = wp.min(best, index[w, j])
    pick = int(0)
    top = wp.float64(-wp.inf)
    most = wp.float64(-wp.inf)
    for j in range(c.shape[1]):
        info = wp.float64(0.0)
        for a in range(3):
            d = c[w, j, a] - c[w, j, a + 3]
            info += d * d / denom
        most = wp.max(most, info)
        if index[w, j] == best and info > top:         # the first of the most informative ties
            top = info
            pick = j
    r = _vec(packed, w, 0)
    step = (cand[w, pick] - r) / step_time
    home = most <= eps_w
    if home:                                           # no sensitivity anywhere: toward theta_hat
        step = (wp.min(wp.max(_vec(packed, w, 3), lo), hi) - r) / dt
    speed = wp.length(step)
    step = step * wp.min(v_max / wp.max(speed, wp.float64(1e-300)), wp.float64(1.0))
    for a in range(3):
        v[w, a] = step[a]
    choice[w] = wp.int64(pick)
    min_index[w] = best
    fallback[w] = home


class DeviceEMGRPlanner(EMGRPlanner):
    """EMGRPlanner whose velocity() runs on `device` (a torch device); conc_fn(points, thetas) takes
    and returns torch tensors there (ForwardModel.predict_on_device with the wind bound in). Its
    logging attributes (choice, index, min_index, fallback) stay there as tensors."""

    def __init__(self, cfg, domain, flight_band, device):
        super().__init__(cfg, domain, flight_band)
        self.device = torch.device(device)
        on = lambda a: torch.as_tensor(a, dtype=torch.float64, device=self.device)
        self._steps, self._offsets = on(cfg.step_radius * self.directions), on(_offsets(cfg.plan_eps))
        self._lo_vec, self._hi_vec = wp.vec3d(*self.lo), wp.vec3d(*self.hi)      # the domain's clip

    def velocity(self, conc_fn, r, theta_hat, gramian=None) -> np.ndarray:
        """v_emgr (W, 3) of EMGRPlanner.velocity; gramian (W, 3, 3) or None."""
        cfg = self.cfg
        r = _vectors("r", r)
        theta_hat = _vectors("theta_hat", theta_hat, r.shape[0])
        n = r.shape[0]
        host = [r, theta_hat]
        if gramian is not None:
            g = np.asarray(gramian, dtype=float)
            if g.shape != (n, 3, 3):
                raise ValueError(f"gramian has shape {g.shape}, expected ({n}, 3, 3)")
            host.append(g.reshape(n, 9))
        packed = upload(np.concatenate(host, axis=1).astype(np.float64), self.device)               # one upload
        m = self._steps.shape[0]
        f64 = dict(dtype=torch.float64, device=self.device)
        cand, probes = torch.empty((n, m, 3), **f64), torch.empty((n, 6 * m, 3), **f64)
        device = wp.device_from_torch(self.device)
        stream = torch_stream(device.alias)
        launch(probe_points, (n, m), [packed, self._steps, self._offsets, self._lo_vec, self._hi_vec, cand, probes],
               device, stream=stream)
        c = conc_fn(probes, packed[:, None, 3:6]).view(n, m, 6)
        index, best, v = torch.empty((n, m), **f64), torch.empty(n, **f64), torch.empty((n, 3), **f64)
        choice = torch.empty(n, dtype=torch.int64, device=self.device)
        fallback = torch.empty(n, dtype=torch.bool, device=self.device)
        launch(choose, n, [c, cand, packed, int(gramian is not None), 4.0 * cfg.plan_eps * cfg.plan_eps, cfg.gamma_w,
                           cfg.eps_w, cfg.lookahead * cfg.dt, cfg.dt, cfg.v_max, self._lo_vec, self._hi_vec, index,
                           choice, best, fallback, v], device, stream=stream)
        self.choice, self.index, self.min_index, self.fallback = choice, index, best, fallback
        return v.cpu().numpy()
