"""Constants of the SAC agent (IV-C) and the rewards (IV-F).

Each default names its source: paper, sim (authors' simulator) or ours (with the reason).
The paper gives the structure (twin critics, Polyak targets, Huber loss, target entropy -dim(A)/2,
a temperature floor, the reward terms and their ordering) but no numbers; the numbers below are the
usual SAC ones (Haarnoja et al. 2018, "SAC: algorithms and applications") or chosen here.
"""
from __future__ import annotations

from dataclasses import dataclass

from ._validate import ConfigError, check_int, check_positive, check_range

__all__ = ["SACConfig", "RewardConfig"]


@dataclass(frozen=True)
class SACConfig:
    """Soft Actor-Critic, Eqs. (sac_objective, actor, q_target)."""

    hidden: tuple = (256, 256)        # hidden layer widths of actor and each critic (ours: standard SAC)
    actor_lr: float = 3e-4            # Adam step size of the actor (ours: standard SAC)
    critic_lr: float = 3e-4           # Adam step size of the twin critics (ours: standard SAC)
    eta_lr: float = 3e-4              # Adam step size of log eta (ours: standard SAC)
    gamma: float = 0.99               # discount gamma (ours: standard SAC; paper: gamma in (0, 1))
    rho: float = 0.005                # Polyak rate: psi_bar <- rho psi + (1 - rho) psi_bar (ours: standard)
    batch_size: int = 256             # minibatch transitions per update (ours: standard SAC)
    buffer_size: int = 1_000_000      # replay capacity [transitions] (ours: standard SAC)
    # The next two are read by the training loop (agents/train.py, the benchmark), not by SACAgent.
    learning_starts: int = 5000       # transitions stored (random actions) before the first update (ours)
    updates_per_step: float = 1.0     # gradient updates per stored transition (ours: standard SAC)
    eta_init: float = 0.2             # initial temperature eta (ours: Haarnoja's fixed-eta value)
    # Hard floor of eta (paper IV-C: "eta >= eta_min to prevent exploration collapse"; the value is
    # ours: 0.01 keeps a visible entropy bonus next to unit-scale step rewards, Eq. r_step).
    eta_min: float = 0.01
    target_entropy_scale: float = 0.5  # target entropy = -scale * dim(A) (paper: -dim(A)/2)
    log_std_min: float = -5.0         # clamp of the actor's log sigma (ours: common choice)
    log_std_max: float = 2.0          # clamp of the actor's log sigma (ours: common choice)
    huber_delta: float = 1.0          # smooth-L1 threshold of the critic loss [reward units] (ours)
    # Updates that train the critics only, before the actor and temperature start to move (ours: a
    # warm-started actor is kept until the critics have evaluated it; 0 = standard SAC).
    critic_warmup: int = 0
    # Fraction of each minibatch drawn from void transitions, those whose state has n_void >= n_0 (the
    # onset of the void authority, Eq. w_void), where the supervisor hands the policy the search for a
    # lost plume (ours; read by the training loop; 0 = uniform replay, the paper's).
    void_fraction: float = 0.0
    # lambda of a behaviour-cloning term lambda E[w |tanh(mu(s)) - a_ref(s)|^2] added to the actor loss
    # when the minibatch carries reference actions a_ref with weights w (ours, in the spirit of TD3+BC;
    # the training loop gives the planner's command outside plume voids, w = 0 inside, so the policy
    # keeps the planner where it is right and learns the search for a lost plume; 0 = plain SAC).
    anchor_weight: float = 0.0

    def __post_init__(self):
        if not isinstance(self.hidden, (tuple, list)) or len(self.hidden) == 0:
            raise ConfigError(f"hidden = {self.hidden!r} must be a non-empty sequence of layer widths")
        for i, n in enumerate(self.hidden):
            check_int(f"hidden[{i}]", n, 1, 1 << 16)
        for name in ("actor_lr", "critic_lr", "eta_lr", "eta_init", "eta_min", "huber_delta"):
            check_positive(name, getattr(self, name))
        check_range("gamma", self.gamma, 0.0, 1.0, lo_open=True, hi_open=True)
        check_range("rho", self.rho, 0.0, 1.0, lo_open=True)
        check_int("batch_size", self.batch_size, 1)
        check_int("buffer_size", self.buffer_size, 1)
        check_int("learning_starts", self.learning_starts, 0)
        if self.buffer_size < self.batch_size:
            raise ConfigError(f"buffer_size = {self.buffer_size!r} must be >= batch_size = {self.batch_size!r}")
        check_positive("updates_per_step", self.updates_per_step)
        if self.eta_init < self.eta_min:
            raise ConfigError(f"eta_init = {self.eta_init!r} must be >= eta_min = {self.eta_min!r}")
        check_range("target_entropy_scale", self.target_entropy_scale, 0.0)
        check_range("log_std_max", self.log_std_max, -20.0, 5.0)
        check_int("critic_warmup", self.critic_warmup, 0)
        check_range("void_fraction", self.void_fraction, 0.0, 1.0)
        check_range("anchor_weight", self.anchor_weight, 0.0)
        check_range("log_std_min", self.log_std_min, -20.0, self.log_std_max, hi_open=True)

    def target_entropy(self, act_dim: int) -> float:
        """H_bar = -scale * dim(A) (paper IV-C: -dim(A)/2) [nats]."""
        return -self.target_entropy_scale * act_dim


@dataclass(frozen=True)
class RewardConfig:
    """Reward terms of Sec. IV-F, Eqs. (r_emd, r_prog, r_step) and the terminal rewards."""

    mu_w: float = 0.1       # gain of the posterior shift [1/m] (ours: a 10 m shift reaches R_max)
    # Jitter deadzone delta_j [m] (paper: "subtracts resampling jitter"; value ours: about the summed
    # mean |jitter| over 3 axes, 3 * 0.8 * sigma_jit, for a jitter std near 0.2 m; retune with the PF).
    delta_j: float = 0.5
    R_max: float = 1.0      # ceiling of R^W1 (ours: same scale as the clip of R^prog)
    # Progress gain mu_p [1/m] (ours: the largest approach per step is v_max dt = 8 * 0.1 = 0.8 m,
    # so a full-speed approach earns exactly the clip value 1).
    mu_p: float = 1.25
    xi: float = -0.01       # time cost per step, xi < 0 (paper: sign; value ours)
    lambda_s: float = 0.05  # safety penalty per m/s of barrier correction ||u_S|| [s/m] (ours)
    R_cl: float = 2.0       # clip of the composite step reward (ours: R^W1 + R^prog <= 2)
    R_plus: float = 100.0   # success reward R_+ (ours; paper: R_+ >> R_o)
    R_o: float = 10.0       # timeout penalty magnitude R_o (ours; paper: R_o > R_c)
    R_c: float = 5.0        # collision penalty magnitude R_c (ours; paper: R_c > R_cl)

    def __post_init__(self):
        check_positive("mu_w", self.mu_w)
        check_range("delta_j", self.delta_j, 0.0)
        check_positive("R_max", self.R_max)
        check_positive("mu_p", self.mu_p)
        check_range("xi", self.xi, None, 0.0, hi_open=True)
        check_range("lambda_s", self.lambda_s, 0.0)
        for name in ("R_cl", "R_plus", "R_o", "R_c"):
            check_positive(name, getattr(self, name))
        # Paper IV-F: R_+ >> R_o > R_c > R_cl (a terminal outcome outweighs any clipped step reward).
        for (hi, lo) in (("R_plus", "R_o"), ("R_o", "R_c"), ("R_c", "R_cl")):
            if not getattr(self, hi) > getattr(self, lo):
                raise ConfigError(f"{hi} = {getattr(self, hi)!r} must be > {lo} = {getattr(self, lo)!r} "
                                  f"(paper IV-F requires R_plus > R_o > R_c > R_cl)")
