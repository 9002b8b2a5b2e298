"""The deterministic meta-supervisor of Sec. IV-B, batched over worlds: estimate fusion, the four
handover signals, the composite blending weight with its stagnation override, and the blend."""
from __future__ import annotations

import numpy as np

from ..config import SupervisorConfig
from ..config._validate import check_array

__all__ = ["Supervisor", "sigmoid"]


def sigmoid(x):
    """Logistic sigmoid 1 / (1 + e^-x), overflow-free."""
    return 0.5 * (1.0 + np.tanh(0.5 * np.asarray(x, dtype=float)))


class Supervisor:
    """Meta-supervisor for ``nworld`` drones.

    Stateless parts: ``fuse``, ``kl_weight``, ``proximity_weight``, ``void_weight``, ``action_weight``,
    ``blend``. ``step`` adds the stagnation override, which needs each world's recent positions:
    a world whose displacement over the last n_stag steps, |r_k - r_{k-n_stag}|, is below delta_stag
    gets omega_act = 1 for the next n_esc steps (this one included). The window (rather than the
    one-step displacement) also catches a drone that dithers between nearby points. The position
    history is discarded while escaping, so a new trigger needs n_stag further steps after the escape.
    """

    def __init__(self, cfg: SupervisorConfig = SupervisorConfig(), nworld: int = 1):
        self.cfg = cfg
        self.nworld = int(nworld)
        self._len = cfg.n_stag + 1
        self._hist = np.zeros((self.nworld, self._len, 3))
        self._count = np.zeros(self.nworld, dtype=np.int64)
        self._head = 0
        self.escape_left = np.zeros(self.nworld, dtype=np.int64)

    def reset(self, worlds=None) -> None:
        """Forget position history and any escape of the given worlds (index array or bool mask; None: all)."""
        sel = slice(None) if worlds is None else worlds
        self._count[sel] = 0
        self.escape_left[sel] = 0

    # --- Eqs. (fusion, fusion_weight) ---
    def fuse(self, theta_mle, theta_pf, d_kl, pf_active):
        """theta_hat (W, 3) of Eq. (fusion) and omega_fuse (W,) of Eq. (fusion_weight):
        omega_fuse = max(sigma((|theta_mle - theta_pf| - d_sigma) / sigma_scale), omega_kl) where the PF is
        active, 0 (theta_hat = theta_mle) where it is not; there theta_pf and d_kl are not read (may be nan)."""
        n = self.nworld
        mle = check_array("theta_mle", theta_mle, (n, 3))
        active = np.asarray(pf_active, dtype=bool).reshape(n)
        pf = np.asarray(theta_pf, dtype=float)
        d = np.asarray(d_kl, dtype=float)
        if pf.shape != (n, 3) or d.shape != (n,):
            raise ValueError(f"theta_pf {pf.shape} and d_kl {d.shape} must be ({n}, 3) and ({n},)")
        pf = check_array("theta_pf", np.where(active[:, None], pf, mle), (n, 3))
        gap = np.linalg.norm(mle - pf, axis=1)
        w = np.maximum(sigmoid((gap - self.cfg.d_sigma) / self.cfg.sigma_scale),
                       self.kl_weight(np.where(active, d, 0.0)))
        w = np.where(active, w, 0.0)
        return (1.0 - w)[:, None] * mle + w[:, None] * pf, w

    # --- the handover signals ---
    def kl_weight(self, d_kl) -> np.ndarray:
        """omega_kl = 1 - exp(-[kappa_kl D_KL - b_kl]^+), Eq. (w_kl); d_kl (W,) finite (0 where none yet)."""
        d = check_array("d_kl", d_kl, (self.nworld,))
        return 1.0 - np.exp(-np.maximum(self.cfg.kappa_kl * d - self.cfg.b_kl, 0.0))

    def proximity_weight(self, r, theta_hat) -> np.ndarray:
        """omega_prox = 1 - [(|r - theta_hat| - d_0) / (d_1 - d_0)]_0^1, Eq. (w_prox)."""
        n, cfg = self.nworld, self.cfg
        dist = np.linalg.norm(check_array("r", r, (n, 3)) - check_array("theta_hat", theta_hat, (n, 3)), axis=1)
        return 1.0 - np.clip((dist - cfg.d_0) / (cfg.d_1 - cfg.d_0), 0.0, 1.0)

    def void_weight(self, n_void) -> np.ndarray:
        """omega_void = [(n_void - n_0) / (n_1 - n_0)]_0^1, Eq. (w_void)."""
        n = check_array("n_void", n_void, (self.nworld,))
        return np.clip((n - self.cfg.n_0) / (self.cfg.n_1 - self.cfg.n_0), 0.0, 1.0)

    def action_weight(self, r, theta_hat, d_kl, n_void) -> np.ndarray:
        """omega_act = max(omega_fl, omega_kl, c_p omega_prox, omega_void), Eq. (w_action), without the
        stagnation override (see ``step``)."""
        return self._signals(r, theta_hat, d_kl, n_void)["w_act"]

    def _signals(self, r, theta_hat, d_kl, n_void) -> dict:
        cfg = self.cfg
        s = {"w_kl": self.kl_weight(d_kl), "w_prox": self.proximity_weight(r, theta_hat),
             "w_void": self.void_weight(n_void)}
        s["w_act"] = np.maximum.reduce([np.full(self.nworld, cfg.omega_fl), s["w_kl"],
                                        cfg.c_p * s["w_prox"], s["w_void"]])
        return s

    def step(self, r, theta_hat, d_kl, n_void):
        """One control step: omega_act (W,) of Eq. (w_action) with the stagnation override, and an info
        dict of each signal (w_kl, w_prox, w_void, w_act before the override, displacement over the
        window (nan until the window is full), stagnant, override, escape_left)."""
        info = self._signals(r, theta_hat, d_kl, n_void)
        r = np.asarray(r, dtype=float)
        self._hist[:, self._head] = r
        self._count = np.minimum(self._count + 1, self._len)
        oldest = self._hist[:, (self._head + 1) % self._len]              # r_{k - n_stag} once full
        self._head = (self._head + 1) % self._len
        full = self._count == self._len
        disp = np.where(full, np.linalg.norm(r - oldest, axis=1), np.nan)
        stagnant = full & (disp < self.cfg.delta_stag)
        self.escape_left[stagnant & (self.escape_left == 0)] = self.cfg.n_esc
        override = self.escape_left > 0
        w_act = np.where(override, 1.0, info["w_act"])
        self.escape_left[override] -= 1
        self._count[override] = 0
        info.update(displacement=disp, stagnant=stagnant, override=override, escape_left=self.escape_left.copy())
        return w_act, info

    # --- Eq. (blend) ---
    @staticmethod
    def blend(v_emgr, v_rl, w_act) -> np.ndarray:
        """u_blend = (1 - omega_act) v_emgr + omega_act v_RL, Eq. (blend); (W, 3), (W, 3), (W,) -> (W, 3)."""
        v_emgr = np.asarray(v_emgr, dtype=float)
        v_rl = np.asarray(v_rl, dtype=float)
        w = np.asarray(w_act, dtype=float)[:, None]
        return (1.0 - w) * v_emgr + w * v_rl
