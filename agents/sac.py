"""Soft Actor-Critic (paper Sec. IV-C), one file, read top to bottom.

    buffer      ReplayBuffer: transitions (s, a, R, s', terminated, truncated), batched over envs
    networks    Actor (squashed Gaussian, Eq. actor) and twin critics QNet with Polyak targets
    target      soft Bellman target, Eq. (q_target); only `terminated` stops the bootstrap
    agent       SACAgent: act(), update() = critic (Huber) -> actor -> temperature -> Polyak
    checkpoint  save()/load(): atomic write, exact round trip (weights, optimisers, RNG states)

The action stored in the buffer is the *executed* action: whatever the caller passes to
ReplayBuffer.add. In the GSL env that is u_safe / v_max (paper IV-E: "the RL agent trains on the
executed safe action"), not the policy's proposal a_k, so the critics learn what was really done.

Randomness is owned by the objects, not the global RNGs: the agent draws its action noise from its
own torch.Generator, the buffer its minibatch indices from its own numpy Generator; both states are
saved in checkpoints, so a restored agent continues bit for bit.
"""
from __future__ import annotations

import copy
import math

import numpy as np
import torch
import torch.nn as nn
import torch.nn.functional as F

from gsl_mujoco.atomic import atomic_write
from gsl_mujoco.config import SACConfig

__all__ = ["ReplayBuffer", "Actor", "QNet", "SACAgent", "soft_bellman_target", "polyak_update",
           "squash_log_prob", "atomic_torch_save"]

LOG2 = math.log(2.0)


# ----------------------------------------------------------------------------------------- buffer
class ReplayBuffer:
    """Ring buffer of transitions; `add` takes B rows at once (one per env), `sample` a minibatch.

    The stored action is the executed one (see the module docstring). `terminated` (a true end:
    success, collision) and `truncated` (a time limit) are kept apart; only `terminated` zeroes the
    bootstrap of Eq. (q_target) (paper IV-F, time-outs are not terminal).
    Rows added with ``focus`` set can be drawn more often: ``sample(B, focus_fraction=f)`` takes
    round(f B) of the B rows from them (ours; f = 0, uniform sampling, is the paper's).
    """

    FIELDS = ("obs", "act", "rew", "next_obs", "terminated", "truncated")

    def __init__(self, obs_dim: int, act_dim: int, capacity: int, device="cpu", seed: int = 0):
        if capacity < 1:
            raise ValueError(f"capacity = {capacity!r} must be >= 1")
        self.obs_dim, self.act_dim, self.capacity = int(obs_dim), int(act_dim), int(capacity)
        self.device = torch.device(device)
        self.rng = np.random.default_rng(seed)
        widths = {"obs": obs_dim, "act": act_dim, "rew": None, "next_obs": obs_dim,
                  "terminated": None, "truncated": None}
        self.data = {k: np.zeros((capacity,) if w is None else (capacity, w), np.float32)
                     for k, w in widths.items()}
        self.focus = np.zeros(capacity, dtype=bool)
        self._focus_rows = None   # np.flatnonzero(focus[:size]), computed when first sampled after a change
        self.ptr = 0    # next row to write
        self.size = 0   # rows filled

    def __len__(self) -> int:
        return self.size

    def add(self, obs, act, rew, next_obs, terminated, truncated, focus=None) -> None:
        """Store B transitions: obs/next_obs (B, obs_dim), act (B, act_dim), the rest (B,); focus (B,)
        bool marks the rows that ``sample`` may draw more often (None: none)."""
        rows = {"obs": obs, "act": act, "rew": rew, "next_obs": next_obs,
                "terminated": terminated, "truncated": truncated}
        rows = {k: np.asarray(v, dtype=np.float32) for k, v in rows.items()}
        b = rows["obs"].shape[0] if rows["obs"].ndim == 2 else -1
        for k, v in rows.items():
            want = (b,) + self.data[k].shape[1:]
            if v.shape != want:
                raise ValueError(f"ReplayBuffer.add: {k} has shape {v.shape}, expected {want} "
                                 f"(B rows, obs_dim = {self.obs_dim}, act_dim = {self.act_dim})")
        focus = np.zeros(b, bool) if focus is None else np.asarray(focus, dtype=bool)
        if focus.shape != (b,):
            raise ValueError(f"ReplayBuffer.add: focus has shape {focus.shape}, expected ({b},)")
        idx = (self.ptr + np.arange(b)) % self.capacity
        for k, v in rows.items():
            self.data[k][idx] = v
        self.focus[idx] = focus
        self._focus_rows = None
        self.ptr = int((self.ptr + b) % self.capacity)
        self.size = int(min(self.size + b, self.capacity))

    def sample(self, batch_size: int, focus_fraction: float = 0.0) -> dict:
        """A minibatch drawn with replacement, as float32 tensors on the buffer's device: uniformly,
        except that round(focus_fraction batch_size) rows come from the focus rows (if any)."""
        if self.size == 0:
            raise ValueError("ReplayBuffer.sample: the buffer is empty")
        if not 0.0 <= focus_fraction <= 1.0:
            raise ValueError(f"focus_fraction = {focus_fraction!r} must lie in [0, 1]")
        n_focus = int(round(focus_fraction * batch_size))
        if n_focus and self._focus_rows is None:
            self._focus_rows = np.flatnonzero(self.focus[:self.size])
        focus = self._focus_rows if n_focus else np.array([], int)
        if focus.size:
            idx = np.concatenate([focus[self.rng.integers(0, focus.size, size=n_focus)],
                                  self.rng.integers(0, self.size, size=int(batch_size) - n_focus)])
        else:
            idx = self.rng.integers(0, self.size, size=int(batch_size))
        return {k: torch.as_tensor(v[idx], device=self.device) for k, v in self.data.items()}

    def state_dict(self) -> dict:
        return {"capacity": self.capacity, "ptr": self.ptr, "size": self.size,
                "rng": self.rng.bit_generator.state, "focus": torch.from_numpy(self.focus[:self.size].copy()),
                "data": {k: torch.from_numpy(v[:self.size].copy()) for k, v in self.data.items()}}

    def load_state_dict(self, state: dict) -> None:
        if state["capacity"] != self.capacity:
            raise ValueError(f"buffer capacity {self.capacity} differs from the checkpoint's {state['capacity']}")
        self.ptr, self.size = int(state["ptr"]), int(state["size"])
        self.rng.bit_generator.state = state["rng"]
        for k, v in state["data"].items():
            self.data[k][:self.size] = v.cpu().numpy()
        self._focus_rows = None
        self.focus[:] = False                     # checkpoints written before focus rows existed have none
        if "focus" in state:
            self.focus[:self.size] = state["focus"].cpu().numpy()


# --------------------------------------------------------------------------------------- networks
def mlp(in_dim: int, hidden, out_dim: int) -> nn.Sequential:
    layers, d = [], in_dim
    for h in hidden:
        layers += [nn.Linear(d, h), nn.ReLU()]
        d = h
    layers.append(nn.Linear(d, out_dim))
    return nn.Sequential(*layers)


def squash_log_prob(x: torch.Tensor, mu: torch.Tensor, log_std: torch.Tensor) -> torch.Tensor:
    """log pi(tanh(x)) for x ~ N(mu, sigma^2), summed over action dims, Eq. (actor).

    Change of variables a = tanh(x): log pi(a) = log N(x) - sum log(1 - tanh(x)^2), with the stable
    form log(1 - tanh(x)^2) = 2 (log 2 - x - softplus(-2x)).
    """
    gauss = -0.5 * ((x - mu) / log_std.exp()) ** 2 - log_std - 0.5 * math.log(2.0 * math.pi)
    log_det = 2.0 * (LOG2 - x - F.softplus(-2.0 * x))
    return (gauss - log_det).sum(-1)


class Actor(nn.Module):
    """Squashed Gaussian policy, Eq. (actor): a = tanh(mu(s) + sigma(s) * eps), eps ~ N(0, I)."""

    def __init__(self, obs_dim: int, act_dim: int, cfg: SACConfig):
        super().__init__()
        self.net = mlp(obs_dim, cfg.hidden, 2 * act_dim)
        self.log_std_min, self.log_std_max = cfg.log_std_min, cfg.log_std_max

    def forward(self, obs: torch.Tensor):
        """mu and log sigma (clamped to [log_std_min, log_std_max]) of the pre-squash Gaussian."""
        mu, log_std = self.net(obs).chunk(2, dim=-1)
        return mu, log_std.clamp(self.log_std_min, self.log_std_max)

    def sample(self, obs: torch.Tensor, generator: torch.Generator | None = None):
        """A reparameterised action in (-1, 1)^A and its log-probability (B,)."""
        mu, log_std = self(obs)
        eps = torch.randn(mu.shape, generator=generator, device=mu.device, dtype=mu.dtype)
        x = mu + log_std.exp() * eps
        return torch.tanh(x), squash_log_prob(x, mu, log_std)

    def deterministic(self, obs: torch.Tensor) -> torch.Tensor:
        """The evaluation action a = tanh(mu(s))."""
        return torch.tanh(self(obs)[0])


class QNet(nn.Module):
    """A critic Q_psi(s, a) -> (B,)."""

    def __init__(self, obs_dim: int, act_dim: int, cfg: SACConfig):
        super().__init__()
        self.net = mlp(obs_dim + act_dim, cfg.hidden, 1)

    def forward(self, obs: torch.Tensor, act: torch.Tensor) -> torch.Tensor:
        return self.net(torch.cat([obs, act], dim=-1)).squeeze(-1)


@torch.no_grad()
def polyak_update(target: nn.Module, online: nn.Module, rho: float) -> None:
    """psi_bar <- rho psi + (1 - rho) psi_bar (paper IV-C: Polyak-averaged targets with rate rho)."""
    for tp, p in zip(target.parameters(), online.parameters()):
        tp.mul_(1.0 - rho).add_(p, alpha=rho)


# ----------------------------------------------------------------------------------------- target
def soft_bellman_target(rew, terminated, q1_next, q2_next, logp_next, gamma: float, eta):
    """Eq. (q_target): G = R + gamma (1 - terminated) [min_j Qbar_j(s', a~) - eta log pi(a~|s')].

    A truncated (timed-out) transition has terminated = 0 and therefore bootstraps (paper IV-F).
    """
    soft_v = torch.minimum(q1_next, q2_next) - eta * logp_next
    return rew + gamma * (1.0 - terminated) * soft_v


# ------------------------------------------------------------------------------------------ agent
class SACAgent:
    """SAC with twin critics, Polyak targets, Huber critic loss and a floored auto-tuned temperature."""

    def __init__(self, obs_dim: int, act_dim: int, cfg: SACConfig | None = None, device="cpu", seed: int = 0):
        self.cfg = cfg = cfg if cfg is not None else SACConfig()
        self.obs_dim, self.act_dim = int(obs_dim), int(act_dim)
        self.device = torch.device(device)
        # Deterministic initial weights from the seed, without touching the global torch RNG.
        with torch.random.fork_rng(devices=[]):
            torch.manual_seed(seed)
            self.actor = Actor(obs_dim, act_dim, cfg).to(self.device)
            self.q1 = QNet(obs_dim, act_dim, cfg).to(self.device)
            self.q2 = QNet(obs_dim, act_dim, cfg).to(self.device)
        self.q1_target, self.q2_target = copy.deepcopy(self.q1), copy.deepcopy(self.q2)
        for p in (*self.q1_target.parameters(), *self.q2_target.parameters()):
            p.requires_grad_(False)
        self.log_eta = torch.tensor(math.log(cfg.eta_init), device=self.device, requires_grad=True)
        self.log_eta_min = math.log(cfg.eta_min)
        self.target_entropy = cfg.target_entropy(act_dim)
        self.actor_opt = torch.optim.Adam(self.actor.parameters(), lr=cfg.actor_lr)
        self.critic_opt = torch.optim.Adam([*self.q1.parameters(), *self.q2.parameters()], lr=cfg.critic_lr)
        self.eta_opt = torch.optim.Adam([self.log_eta], lr=cfg.eta_lr)
        self.generator = torch.Generator(device=self.device)
        self.generator.manual_seed(seed)
        self.n_updates = 0

    # --- temperature ---
    def _eta(self) -> torch.Tensor:
        """eta = max(exp(log eta), eta_min) as a constant tensor (paper IV-C: hard floor)."""
        return self.log_eta.detach().exp().clamp(min=self.cfg.eta_min)

    @property
    def eta(self) -> float:
        """The current temperature; never below cfg.eta_min."""
        return max(float(self.log_eta.detach().exp()), self.cfg.eta_min)

    # --- acting ---
    def act(self, obs, deterministic: bool = False) -> np.ndarray:
        """Actions (B, act_dim) in [-1, 1] for observations (B, obs_dim); tanh(mu) when deterministic."""
        obs = torch.as_tensor(obs, dtype=torch.float32, device=self.device)
        if obs.ndim != 2 or obs.shape[1] != self.obs_dim:
            raise ValueError(f"act: obs has shape {tuple(obs.shape)}, expected (B, {self.obs_dim})")
        with torch.no_grad():
            a = self.actor.deterministic(obs) if deterministic else self.actor.sample(obs, self.generator)[0]
        return a.cpu().numpy()

    # --- learning ---
    def q_target(self, rew, next_obs, terminated) -> torch.Tensor:
        """Eq. (q_target) with a~ ~ pi(.|s') and the target critics."""
        with torch.no_grad():
            a_next, logp_next = self.actor.sample(next_obs, self.generator)
            return soft_bellman_target(rew, terminated, self.q1_target(next_obs, a_next),
                                       self.q2_target(next_obs, a_next), logp_next,
                                       self.cfg.gamma, self._eta())

    def update(self, batch: dict) -> dict:
        """One gradient step of critics, actor and temperature, then the Polyak step of the targets.
        A batch may carry reference actions "ref_act" (B, act_dim) and weights "ref_weight" (B,) for
        SACConfig.anchor_weight."""
        cfg = self.cfg
        obs, act, rew = batch["obs"], batch["act"], batch["rew"]
        target = self.q_target(rew, batch["next_obs"], batch["terminated"])

        # Critics: Huber loss to the soft Bellman target (paper IV-C).
        q1, q2 = self.q1(obs, act), self.q2(obs, act)
        critic_loss = (F.huber_loss(q1, target, delta=cfg.huber_delta)
                       + F.huber_loss(q2, target, delta=cfg.huber_delta))
        self.critic_opt.zero_grad()
        critic_loss.backward()
        self.critic_opt.step()

        # Actor and temperature wait cfg.critic_warmup updates (the critics first evaluate the policy).
        actor_loss = eta_loss = anchor_loss = torch.zeros(())
        logp = torch.zeros(1)
        if self.n_updates >= cfg.critic_warmup:
            # Actor: minimise E[eta log pi(a|s) - min_j Q_j(s, a)], a reparameterised (Eq. sac_objective).
            a_new, logp = self.actor.sample(obs, self.generator)
            q_new = torch.minimum(self.q1(obs, a_new), self.q2(obs, a_new))
            actor_loss = (self._eta() * logp - q_new).mean()
            if cfg.anchor_weight and "ref_act" in batch:    # SACConfig.anchor_weight (ours)
                gap = ((self.actor.deterministic(obs) - batch["ref_act"]) ** 2).sum(dim=-1)
                anchor_loss = (batch["ref_weight"] * gap).mean()
                actor_loss = actor_loss + cfg.anchor_weight * anchor_loss
            self.actor_opt.zero_grad()
            actor_loss.backward()   # also leaves gradients on the critics; critic_opt.zero_grad clears them
            self.actor_opt.step()

            # Temperature: move log eta so that the entropy -E[log pi] approaches H_bar, then floor it.
            eta_loss = -(self.log_eta * (logp.detach() + self.target_entropy)).mean()
            self.eta_opt.zero_grad()
            eta_loss.backward()
            self.eta_opt.step()
            with torch.no_grad():
                self.log_eta.clamp_(min=self.log_eta_min)

        polyak_update(self.q1_target, self.q1, cfg.rho)
        polyak_update(self.q2_target, self.q2, cfg.rho)
        self.n_updates += 1
        return {"critic_loss": critic_loss.item(), "actor_loss": actor_loss.item(), "eta": self.eta,
                "entropy": -logp.detach().mean().item(), "q_mean": (0.5 * (q1 + q2)).detach().mean().item(),
                "eta_loss": eta_loss.item(), "anchor_loss": anchor_loss.item()}

    # --- checkpoints ---
    def state_dict(self) -> dict:
        """Networks, targets, optimisers, temperature, update count and the action RNG state."""
        return {"obs_dim": self.obs_dim, "act_dim": self.act_dim, "n_updates": self.n_updates,
                "actor": self.actor.state_dict(), "q1": self.q1.state_dict(), "q2": self.q2.state_dict(),
                "q1_target": self.q1_target.state_dict(), "q2_target": self.q2_target.state_dict(),
                "log_eta": self.log_eta.detach().clone(),
                "actor_opt": self.actor_opt.state_dict(), "critic_opt": self.critic_opt.state_dict(),
                "eta_opt": self.eta_opt.state_dict(), "generator": self.generator.get_state()}

    def load_state_dict(self, state: dict) -> None:
        if (state["obs_dim"], state["act_dim"]) != (self.obs_dim, self.act_dim):
            raise ValueError(f"checkpoint has obs_dim, act_dim = {state['obs_dim']}, {state['act_dim']}; "
                             f"this agent has {self.obs_dim}, {self.act_dim}")
        for name in ("actor", "q1", "q2", "q1_target", "q2_target", "actor_opt", "critic_opt", "eta_opt"):
            getattr(self, name).load_state_dict(state[name])
        with torch.no_grad():
            self.log_eta.copy_(state["log_eta"])
        self.generator.set_state(state["generator"].cpu())
        self.n_updates = int(state["n_updates"])

    def save(self, path, buffer: ReplayBuffer | None = None, **extra) -> None:
        """Write a checkpoint atomically (temp file in the same folder, fsync, os.replace); `extra`
        entries (tensors, numbers, strings, dicts of them) are stored beside the agent."""
        atomic_torch_save({"agent": self.state_dict(),
                           "buffer": None if buffer is None else buffer.state_dict(), **extra}, path)

    def load(self, path, buffer: ReplayBuffer | None = None) -> dict:
        """Restore a checkpoint written by save(); also the buffer when one is given and was saved.
        Returns the whole checkpoint (for the extra entries)."""
        ckpt = torch.load(path, map_location=self.device, weights_only=True)
        self.load_state_dict(ckpt["agent"])
        if buffer is not None:
            if ckpt.get("buffer") is None:
                raise ValueError(f"{path} holds no replay buffer")
            buffer.load_state_dict(ckpt["buffer"])
        return ckpt


def atomic_torch_save(obj, path) -> None:
    """torch.save, atomically (gsl_mujoco.atomic): `path` is old or new, never partial."""
    atomic_write(path, lambda f: torch.save(obj, f), "wb")
