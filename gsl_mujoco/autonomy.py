"""The onboard autonomy of one drone per world, in the order of the paper's Fig. 1 and Algorithm 1.

Each control step has two halves, because the policy acts between them:

``perceive(r, wind, y)``  measurement -> MLE (Eq. proj_mle) and PF (Eq. pf_update) -> KL mismatch
                          (Eq. kl_mismatch) -> fusion (Eq. fusion) -> Gramian W_k (Eq. W_accum) and
                          planner v_emgr (Eq. planner_phi) -> meta weight omega_act (Eq. w_action)
                          -> the 15-D state s_k (Eq. state).
``act(a, r, obstacles)``  v_RL = v_max a -> blend (Eq. blend) -> RCBF (Eq. rcbf_qp) -> u_safe.

Phase 0 (Algorithm 1): until the plume is detected and the MLE has an estimate, the drone flies the
deterministic search (perimeter sweep, then Lévy flights) and the estimators only see detections.
Phase 1: every measurement updates the estimators; the command blends EMGR and the RL action.

`method` selects the paper's configurations (Table I):
  "emgr"        MLE + EMGR planner (no PF, no KL, no RL: omega_act = 0)
  "emgr-pf-kl"  MLE + PF fused by Eqs. (fusion, fusion_weight) with the KL signal (no RL)
  "sac"         the full residual architecture: MLE + PF + KL + EMGR blended with the policy
Everything is batched over worlds (leading axis W).
"""
from __future__ import annotations

import functools
from dataclasses import dataclass, field

import numpy as np

from .config import (ConfigError, EMGRConfig, ForwardConfig, KLConfig, MLEConfig, ParticleFilterConfig,
                     PlumeConfig, RCBFConfig, SearchConfig, SensorConfig, StateConfig, SupervisorConfig)
from .estimation.kl import window_mismatch
from .estimation.mle import MLE
from .estimation.particle_filter import ParticleFilter
from .estimation.particle_filter_device import DeviceParticleFilter
from .planning.emgr import EMGRPlanner, ObservabilityGramian
from .planning.emgr_device import DeviceEMGRPlanner
from .planning.search import Phase0Search
from .planning.supervisor import Supervisor
from .safety.rcbf import RCBF
from .sensing import compress, detected, signal
from .state import build_state
from .timing import BlockTimer
from .warp_util import priority_stream, resolve_device, upload

METHODS = ("emgr", "emgr-pf-kl", "sac")


def _on_priority_stream(method):
    """An Onboard method whose device work (warp backend on a GPU) runs on the high-priority stream
    (warp_util.priority_stream), ahead of the plume step in flight."""
    @functools.wraps(method)
    def run(self, *args, **kwargs):
        with priority_stream(self._stream_device):
            return method(self, *args, **kwargs)
    return run


@dataclass(frozen=True)
class AutonomyConfig:
    """The blocks' configurations, gathered (defaults: each block's own)."""

    sensor: SensorConfig = field(default_factory=SensorConfig)
    forward: ForwardConfig = field(default_factory=ForwardConfig)
    mle: MLEConfig = field(default_factory=MLEConfig)
    pf: ParticleFilterConfig = field(default_factory=ParticleFilterConfig)
    kl: KLConfig = field(default_factory=KLConfig)
    emgr: EMGRConfig = field(default_factory=EMGRConfig)
    search: SearchConfig = field(default_factory=SearchConfig)
    supervisor: SupervisorConfig = field(default_factory=SupervisorConfig)
    state: StateConfig = field(default_factory=StateConfig)
    rcbf: RCBFConfig = field(default_factory=RCBFConfig)
    flight_band: tuple = (4.0, 60.0)      # z range [m] (paper V-A)
    v_max: float = 8.0                    # [m/s] (paper V-A)


class Onboard:
    """The autonomy stack of `nworld` drones (one per world)."""

    def __init__(self, plume_cfg: PlumeConfig, nworld: int = 1, method: str = "sac",
                 cfg: AutonomyConfig | None = None, seeds=None, timer: BlockTimer | None = None,
                 device: str = "cpu"):
        if method not in METHODS:
            raise ConfigError(f"method = {method!r} is not one of {list(METHODS)}")
        cfg = cfg or AutonomyConfig()
        # with forward.backend "warp" the forward model, the MLE's search, the particle ensembles and
        # the planner's work run on `device` (the plume's); the rest in numpy
        self.on_device = cfg.forward.backend == "warp"
        self._stream_device = resolve_device(device) if self.on_device else "cpu"
        with priority_stream(self._stream_device):
            self._build(plume_cfg, nworld, method, cfg, seeds, timer, device)

    def _build(self, plume_cfg, nworld, method, cfg, seeds, timer, device) -> None:
        """The blocks and the per-world state of the stack (their device arrays made on its stream)."""
        self.cfg = cfg
        self.plume_cfg, self.nworld, self.method = plume_cfg, int(nworld), method
        self.use_pf = method in ("emgr-pf-kl", "sac")
        self.use_rl = method == "sac"
        self.timer = timer or BlockTimer()
        W = self.nworld
        seeds = np.arange(W) if seeds is None else np.asarray(seeds, dtype=np.int64).reshape(W)
        self.mle = MLE(cfg.mle, plume_cfg, W, sensor_cfg=cfg.sensor, forward_cfg=cfg.forward, device=device)
        filter_class = DeviceParticleFilter if self.on_device else ParticleFilter
        self.pf = filter_class(cfg.pf, plume_cfg, W, seed=seeds, sensor_cfg=cfg.sensor, forward_cfg=cfg.forward,
                               device=device)
        self.forward = self.mle.forward
        self.gramian = ObservabilityGramian(cfg.emgr, W)
        self.planner = (DeviceEMGRPlanner(cfg.emgr, plume_cfg.domain, cfg.flight_band, self.forward.device)
                        if self.on_device else EMGRPlanner(cfg.emgr, plume_cfg.domain, cfg.flight_band))
        self.search = Phase0Search(cfg.search, W, plume_cfg.domain, cfg.flight_band)
        self.supervisor = Supervisor(cfg.supervisor, W)
        self.rcbf = RCBF(cfg.rcbf, W)
        # per-world state of the stack
        self.phase = np.zeros(W, dtype=np.int64)          # 0: search, 1: tracking (Algorithm 1)
        self.phase1_steps = np.zeros(W, dtype=np.int64)   # tracking steps so far
        self.n_void = np.zeros(W, dtype=np.int64)         # steps since the last detection
        self.theta_hat = np.zeros((W, 3))
        self.d_kl = np.zeros(W)
        self.w_fuse = np.zeros(W)
        self.w_act = np.zeros(W)
        self.v_emgr = np.zeros((W, 3))
        self.v_search = np.zeros((W, 3))

    # --- episode bookkeeping ---
    @_on_priority_stream
    def reset(self, r0, worlds=None, seeds=None) -> None:
        """Start new episodes in the given worlds (index array; None: all) with the drones at r0
        (W, 3) [m] (full length; only the rows of `worlds` are used): every estimator, Gramian and
        counter of those worlds is forgotten. seeds (W,) (full length) re-seed the worlds' random
        streams (search and particle filter); without them the streams continue."""
        idx = np.arange(self.nworld) if worlds is None else np.atleast_1d(np.asarray(worlds, dtype=int))
        if idx.size == 0:
            return
        for block in (self.mle, self.gramian, self.supervisor):
            block.reset(idx)
        self.pf.reset(idx, seeds=seeds)
        self.search.reset(r0, idx, seeds=seeds)
        for a in (self.phase, self.phase1_steps, self.n_void, self.d_kl, self.w_fuse, self.w_act,
                  self.v_emgr, self.v_search):
            a[idx] = 0
        self.theta_hat[idx] = self.mle.bounds.mean(axis=1)

    @_on_priority_stream
    def initial_state(self, r, wind, y) -> np.ndarray:
        """The state (W,15) of drones that have just been reset, from a measurement at their spawn,
        without feeding it to the estimators (it changes no block's state)."""
        sig = signal(np.asarray(y, dtype=float), self.cfg.sensor)
        return self._state(r, wind, sig, detected(sig, self.cfg.sensor))

    def _state(self, r, wind, sig, det) -> np.ndarray:
        """Eq. (state) from the measurement and the blocks' current outputs."""
        cfg = self.cfg
        entropy = self.pf.entropy if self.use_pf else np.full(self.nworld, np.log(cfg.pf.particles))
        return build_state(r, wind, compress(sig, cfg.sensor), det, self.v_emgr, self.d_kl, entropy,
                           self.n_void, self.gramian.inverse_trace, n_particles=cfg.pf.particles,
                           cfg=cfg.state, domain=self.plume_cfg.domain)

    # --- first half of a step ---
    @_on_priority_stream
    def perceive(self, r, wind, y, active=None) -> np.ndarray:
        """Run estimation, fusion, Gramians, planner and supervisor; return the 15-D state (W,15).
        `active` (W,) bool: worlds whose episode is over (False) feed no estimator (saves their cost)."""
        cfg = self.cfg
        r, wind, y = (np.asarray(a, dtype=float) for a in (r, wind, y))
        active = np.ones(self.nworld, bool) if active is None else np.asarray(active, dtype=bool)
        sig = signal(y, cfg.sensor)
        det = detected(sig, cfg.sensor)
        self.n_void = np.where(det, 0, self.n_void + 1)
        tracking = self.phase == 1
        # Algorithm 1: Phase 0 updates the estimators on detections only, Phase 1 on every measurement.
        enters = (det | tracking) & active
        t = self.timer
        with t("mle"):
            self.mle.add(y, r, wind, mask=enters)
            u_f = self.mle.filtered_wind
            theta_mle, valid = self.mle.estimate()
        if self.use_pf:
            with t("pf"):
                self.pf.update(y, r, u_f, mask=enters, anchor=np.where(valid[:, None], theta_mle, np.nan))
        # Phase switch: plume detected and an estimate available.
        start = (~tracking) & det & valid
        self.phase[start] = 1
        tracking = self.phase == 1
        self.phase1_steps[tracking] += 1

        with t("kl"):                    # for the worlds with an estimate only
            rows = np.flatnonzero(valid)
            self.d_kl = np.zeros(self.nworld)
            if rows.size:
                newest = self.mle.newest_on_device if self.on_device else self.mle.newest
                self.d_kl[rows] = window_mismatch(newest(rows, cfg.kl.buffer), theta_mle[rows], self.forward, cfg.kl)
        with t("supervisor"):
            if self.use_pf:
                fusing = tracking & valid if cfg.supervisor.pf_fusion == "mle_valid" else tracking
                self.theta_hat, self.w_fuse = self.supervisor.fuse(theta_mle, self.pf.estimate, self.d_kl,
                                                                   fusing)
            else:
                self.theta_hat, self.w_fuse = theta_mle, np.zeros(self.nworld)

        def conc_fn(rows, on_device=False):
            """C(r; theta) of the worlds rows, each with its filtered wind (over torch tensors on the
            forward model's device if on_device)."""
            if on_device:
                wind = upload(u_f[rows], self.planner.device)
                return lambda points, thetas: self.forward.predict_on_device(points, wind, thetas)
            return lambda points, thetas: self.forward.predict(points, u_f[rows], thetas)

        with t("gramian_planner"):       # for the tracking worlds only (Algorithm 1's Phase 1)
            learn, plan = np.flatnonzero(tracking & active), np.flatnonzero(tracking)
            self.gramian.update(conc_fn(learn), r[learn], self.theta_hat[learn], worlds=learn)
            self.v_emgr = np.zeros((self.nworld, 3))
            if plan.size:
                self.v_emgr[plan] = self.planner.velocity(conc_fn(plan, self.on_device), r[plan],
                                                          self.theta_hat[plan], self.gramian.W[plan])
        with t("search"):
            self.v_search = self.search.velocity(r, wind)
        if self.use_rl:
            with t("supervisor"):
                w_act, _ = self.supervisor.step(r, self.theta_hat, self.d_kl, self.n_void)
                self.w_act = np.where(tracking, w_act, 0.0)
        return self._state(r, wind, sig, det)

    @_on_priority_stream
    def posterior_shift(self, worlds) -> np.ndarray:
        """Delta W1 of Eq. (r_emd) (n,) of the worlds (n,): the particle filter's posterior_shift."""
        return self.pf.posterior_shift(worlds)

    # --- second half of a step ---
    @_on_priority_stream
    def act(self, action, r, obstacles, counts) -> tuple:
        """u_safe (W,3) from the policy's action (W,3) in [-1,1] (ignored unless method 'sac'), and
        an info dict: 'u_blend', 'u_safe', 'phase', 'w_act', 'w_fuse', plus the RCBF's statistics."""
        v_max = self.cfg.v_max
        tracking = (self.phase == 1)[:, None]
        if self.use_rl:
            v_rl = v_max * np.clip(np.asarray(action, dtype=float), -1.0, 1.0)
            v_track = Supervisor.blend(self.v_emgr, v_rl, self.w_act)
        else:
            v_track = self.v_emgr
        u_blend = np.where(tracking, v_track, self.v_search)
        with self.timer("rcbf"):
            u_safe, info = self.rcbf.filter(u_blend, r, obstacles, counts)
        info.update(u_blend=u_blend, u_safe=u_safe, phase=self.phase.copy(), w_act=self.w_act.copy(),
                    w_fuse=self.w_fuse.copy())
        return u_safe, info
