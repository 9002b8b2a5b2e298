"""The EMGR planner of Eq. (planner_phi) as torch work on the forward model's device ("warp" backend).

EMGRPlanner.velocity (emgr.py) step for step: the candidates, their planning sensitivities psi of
Eq. (planner_phi) in one forward call (ForwardModel.predict_on_device), the Gramians
A_j = gamma_w W_k + psi_j psi_j^T / (4 eps^2), their smallest eigenvalues in one kernel (sym3.py, Jacobi
where the host planner calls LAPACK), and the choice with its ties and fallback; the drones'
velocities are what comes back. For the same inputs the velocities are the host planner's up to
float64 round-off of the eigenvalues (so a near-tie of two candidates may fall the other way).
"""
from __future__ import annotations

import numpy as np
import torch

from ..warp_util import upload
from .emgr import EMGRPlanner, _offsets, _vectors
from .sym3 import smallest_eigenvalues

__all__ = ["DeviceEMGRPlanner"]


class DeviceEMGRPlanner(EMGRPlanner):
    """EMGRPlanner whose velocity() runs on `device` (a torch device); conc_fn(points, thetas) takes
    and returns torch tensors there (ForwardModel.predict_on_device with the wind bound in). Its
    logging attributes (choice, index, min_index, fallback) stay there as tensors."""

    def __init__(self, cfg, domain, flight_band, device):
        super().__init__(cfg, domain, flight_band)
        self.device = torch.device(device)
        on = lambda a: torch.as_tensor(a, dtype=torch.float64, device=self.device)
        self._directions, self._lo_t, self._hi_t = on(self.directions), on(self.lo), on(self.hi)
        self._offsets = on(_offsets(cfg.plan_eps))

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
        r_t, theta_t = packed[:, :3], packed[:, 3:6]
        clip = lambda x: torch.maximum(torch.minimum(x, self._hi_t), self._lo_t)
        cand = clip(r_t[:, None, :] + cfg.step_radius * self._directions)              # (n, M, 3)
        m = cand.shape[1]
        probes = (cand[:, :, None, :] + self._offsets).reshape(n, 6 * m, 3)
        c = conc_fn(probes, theta_t[:, None, :]).reshape(n, m, 6)
        psi = c[..., :3] - c[..., 3:]
        psi_gram = psi[..., :, None] * psi[..., None, :] / (4.0 * cfg.plan_eps * cfg.plan_eps)
        a = psi_gram
        if gramian is not None:
            a = cfg.gamma_w * packed[:, 6:].reshape(n, 3, 3)[:, None] + psi_gram
        sigma_min = smallest_eigenvalues(a).clamp(min=0.0)
        index = 1.0 / sigma_min.clamp(min=cfg.eps_w)                                  # (n, M)
        info = torch.diagonal(psi_gram, dim1=2, dim2=3).sum(dim=-1)                    # (n, M)
        best = index.min(dim=1, keepdim=True).values
        choice = torch.argmax(torch.where(index == best, info, -torch.inf), dim=1)
        v = (cand[torch.arange(n, device=self.device), choice] - r_t) / (cfg.lookahead * cfg.dt)
        fallback = info.max(dim=1, keepdim=True).values <= cfg.eps_w
        v = torch.where(fallback, (clip(theta_t) - r_t) / cfg.dt, v)
        speed = torch.linalg.vector_norm(v, dim=1, keepdim=True)
        v = v * torch.clamp(cfg.v_max / speed.clamp(min=1e-300), max=1.0)
        self.choice, self.index, self.min_index, self.fallback = choice, index, best[:, 0], fallback[:, 0]
        return v.cpu().numpy()
