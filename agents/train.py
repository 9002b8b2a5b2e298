"""Training of the residual SAC agent on a vector env (paper IV-C, IV-D and Algorithm 1).

One `Trainer` runs one curriculum stage: it collects transitions from a gymnasium vector env whose
autoreset mode is SAME_STEP (the final observation of an ended episode arrives in
``info["final_obs"]``), stores the *executed* action (``info["executed_action"]``, the paper's
u_safe / v_max, when the env reports it), and updates the agent. Time-outs bootstrap: only
``terminated`` reaches the buffer as terminal (paper IV-F, Pardo et al.).

Everything needed to continue lives in the run folder and is written atomically:
``checkpoint.pt`` (networks, optimisers, temperature, replay buffer, RNG states) and
``progress.json`` (counters, episode statistics). With an evaluation function, the starting policy
(after the warm start, or the previous stage's) is evaluated first and then every ``eval_every``
transitions; the best so far (highest success rate, ties to the later one) is kept as
``policy_best.pt`` (actor only, what `gsl eval` loads) and ``agent_best.pt`` (all networks, what the
next curriculum stage starts from). ``resume=True`` continues after an interruption;
only the episodes that were in flight are restarted. TensorBoard scalars go to ``tb/``.
"""
from __future__ import annotations

import json
import os
import platform
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Callable

import numpy as np
import torch

from gsl_mujoco.atomic import atomic_write_json
from gsl_mujoco.autonomy import AutonomyConfig
from gsl_mujoco.config import ConfigError, SACConfig
from gsl_mujoco.config._validate import check_int, check_positive
from gsl_mujoco.config.overrides import apply_overrides
from gsl_mujoco.state import STATE_DIM

from .policies import planner_command, void_states
from .sac import ReplayBuffer, SACAgent


@dataclass
class TrainSettings:
    """What a training run does; stored in the run folder as settings.json."""

    out: str
    total_steps: int = 50_000          # transitions to store (over all envs; Phase 1 only for GSL)
    seed: int = 0
    device: str = "cpu"
    eval_every: int = 10_000           # transitions between evaluations
    eval_episodes: int = 10
    checkpoint_every: int = 5_000      # transitions between checkpoints
    log_every: int = 1_000             # transitions between TensorBoard scalar writes
    init_from: str | None = None       # checkpoint to start from (curriculum: the previous stage)
    label: str = ""                    # e.g. "stage1"
    # Behaviour-cloning warm start on the planner's command (carried by the state's EMGR hint)
    # before the first SAC update (ours, not in the paper; 0 disables it; skipped when starting
    # from a checkpoint): see warm_start_on_hint.
    bc_steps: int = 0
    sac: dict = field(default_factory=dict)   # overrides of SACConfig fields
    autonomy_overrides: dict = field(default_factory=dict)   # `--set` onboard constants (AutonomyConfig)

    def __post_init__(self):
        check_int("total_steps", self.total_steps, 1)
        check_int("eval_every", self.eval_every, 1)
        check_int("eval_episodes", self.eval_episodes, 0)
        check_int("checkpoint_every", self.checkpoint_every, 1)
        check_positive("log_every", self.log_every)


def warm_start_on_hint(agent: SACAgent, states: np.ndarray, steps: int, lr: float = 1e-3,
                       batch: int = 256, seed: int = 0) -> float:
    """Fit the actor's mean action tanh(mu(s)) to the planner's command carried by the state's hint
    (Eq. emgr_hint, see planner_command), so that the untrained policy flies what the EMGR planner
    would instead of pulling against it wherever the supervisor hands it authority; SAC then
    improves on that (ours, not in the paper). Returns the final MSE."""
    obs = torch.as_tensor(states, dtype=torch.float32, device=agent.device)
    target = planner_command(obs).clamp(-0.999, 0.999)
    opt = torch.optim.Adam(agent.actor.parameters(), lr=lr)
    g = torch.Generator().manual_seed(seed)
    loss = torch.zeros(())
    for _ in range(steps):
        idx = torch.randint(0, len(obs), (min(batch, len(obs)),), generator=g).to(agent.device)
        loss = ((agent.actor.deterministic(obs[idx]) - target[idx]) ** 2).mean()
        opt.zero_grad()
        loss.backward()
        opt.step()
    return loss.item()


def hardware() -> dict:
    info = {"machine": platform.machine(), "cpus": os.cpu_count(), "torch": torch.__version__}
    if torch.cuda.is_available():
        info["gpu"] = torch.cuda.get_device_name(0)
    return info


class EpisodeStats:
    """Running returns, lengths and outcomes of finished episodes (for logs and progress.json).
    Episodes cut short by a plume re-sampling (outcome 'resampled') are kept but left out of the
    success rate."""

    def __init__(self, num_envs: int):
        self.returns = np.zeros(num_envs)
        self.lengths = np.zeros(num_envs, dtype=np.int64)
        self.finished: list = []          # dicts: return, length, outcome

    def add(self, rewards, done, infos) -> None:
        self.returns += rewards
        self.lengths += 1
        outcomes = infos.get("outcome")
        for i in np.flatnonzero(done):
            outcome = str(outcomes[i]) if outcomes is not None else ""
            self.finished.append({"return": float(self.returns[i]), "length": int(self.lengths[i]),
                                  "outcome": outcome})
            self.returns[i] = 0.0
            self.lengths[i] = 0

    def recent(self, n: int = 50) -> dict:
        last = self.finished[-n:]
        if not last:
            return {}
        out = {"return": float(np.mean([e["return"] for e in last])),
               "length": float(np.mean([e["length"] for e in last]))}
        judged = [e for e in last if e["outcome"] and e["outcome"] != "resampled"]
        if judged:
            out["success_rate"] = float(np.mean([e["outcome"] == "success" for e in judged]))
        return out


class Trainer:
    """SAC on a SAME_STEP-autoreset vector env; checkpoints atomically and resumes exactly."""

    def __init__(self, settings: TrainSettings, make_env: Callable[[int], object],
                 evaluate: Callable[[SACAgent, int], dict] | None = None, resume: bool = False):
        self.settings = settings
        self.out = Path(settings.out)
        self.out.mkdir(parents=True, exist_ok=True)
        self.make_env, self.evaluate = make_env, evaluate
        self.ckpt_path, self.progress_path = self.out / "checkpoint.pt", self.out / "progress.json"
        self.env = make_env(settings.seed)
        obs_dim = int(np.prod(self.env.single_observation_space.shape))
        act_dim = int(np.prod(self.env.single_action_space.shape))
        self.cfg = SACConfig(**settings.sac)
        self._stack = apply_overrides(AutonomyConfig(), settings.autonomy_overrides)   # the onboard constants
        self.agent = SACAgent(obs_dim, act_dim, self.cfg, device=settings.device, seed=settings.seed)
        self.buffer = ReplayBuffer(obs_dim, act_dim, self.cfg.buffer_size, device=settings.device,
                                   seed=settings.seed)
        self.progress = {"steps": 0, "updates": 0, "episodes": [], "evaluations": [],
                         "wall_time_s": 0.0, "resumed": 0}
        self.rng = np.random.default_rng(settings.seed)
        if resume:
            self._resume()
        elif settings.init_from:
            self._init_from(settings.init_from)
        atomic_write_json(self.out / "settings.json",
                          {"settings": asdict(settings), "sac": asdict(self.cfg), "hardware": hardware()})
        self.stats = EpisodeStats(self.env.num_envs)
        self.stats.finished = self.progress["episodes"]

    def _void(self, states: np.ndarray) -> np.ndarray:
        """Which GSL states (B,15) lie in a void, with the onboard constants of this run (void_states)."""
        return void_states(states, self._stack.supervisor.n_0, self._stack.state.n_max)

    def _in_void(self, states: np.ndarray):
        """The focus rows of the replay (SACConfig.void_fraction): states in a void; None (no focus)
        without void replay and for envs whose states are not the GSL state."""
        if not self.cfg.void_fraction or states.shape[1] != STATE_DIM:
            return None
        return self._void(states)

    def _anchored(self, batch: dict) -> dict:
        """The minibatch with the reference actions of SACConfig.anchor_weight: the planner's command
        (planner_command), weighted 0 in plume voids and 1 elsewhere (GSL states only)."""
        obs = batch["obs"]
        if not self.cfg.anchor_weight or obs.shape[1] != STATE_DIM:
            return batch
        void = self._void(obs.cpu().numpy())
        batch["ref_act"] = planner_command(obs).clamp(-0.999, 0.999)
        batch["ref_weight"] = torch.as_tensor(~void, dtype=torch.float32, device=obs.device)
        return batch

    # --- persistence ---
    def _init_from(self, path: str) -> None:
        """Curriculum: start from the previous stage's networks (pi_i <- pi_{i-1}), fresh buffer."""
        self.agent.load(path)

    def _resume(self) -> None:
        if not self.ckpt_path.is_file() or not self.progress_path.is_file():
            raise FileNotFoundError(f"--resume {self.out}: no checkpoint.pt/progress.json there to resume")
        stored = self.out / "settings.json"
        if stored.is_file():
            before = json.loads(stored.read_text())["settings"].get("autonomy_overrides", {})
            if before != self.settings.autonomy_overrides:
                raise ConfigError(f"--resume {self.out}: the run was trained with --set {before}, not "
                                  f"{self.settings.autonomy_overrides}; resume it with the same onboard constants")
        ckpt = self.agent.load(self.ckpt_path, self.buffer)
        self.rng.bit_generator.state = ckpt["numpy_rng"]
        self.progress = json.loads(self.progress_path.read_text())
        self.progress["resumed"] += 1

    def save(self) -> None:
        """Checkpoint first, then progress: a crash in between leaves a checkpoint that is newer, never older."""
        self.agent.save(self.ckpt_path, self.buffer, numpy_rng=self.rng.bit_generator.state,
                        steps=self.progress["steps"])
        atomic_write_json(self.progress_path, self.progress)

    def export_policy(self, path: Path) -> None:
        """A small file holding only the actor (what `gsl eval --method sac` loads) and the onboard
        constants it was trained with (policies.policy_constants), which it then flies with."""
        from .sac import atomic_torch_save

        atomic_torch_save({"actor": self.agent.actor.state_dict(), "obs_dim": self.agent.obs_dim,
                           "act_dim": self.agent.act_dim, "sac": asdict(self.cfg),
                           "label": self.settings.label, "steps": self.progress["steps"],
                           "autonomy_overrides": dict(self.settings.autonomy_overrides)}, path)

    # --- the loop ---
    def run(self, progress_bar: bool = True) -> dict:
        from torch.utils.tensorboard import SummaryWriter
        from tqdm import tqdm

        s, env, agent = self.settings, self.env, self.agent
        writer = SummaryWriter(str(self.out / "tb"), purge_step=self.progress["steps"] or None)
        seed = s.seed + 7919 * self.progress["resumed"]
        obs, _ = env.reset(seed=seed)
        n = env.num_envs
        start, wall0 = self.progress["steps"], self.progress["wall_time_s"]
        t0 = time.perf_counter()
        bar = tqdm(total=s.total_steps, initial=start, unit="step", disable=not progress_bar,
                   desc=s.label or "train")
        next_log = start + s.log_every
        next_ckpt = start + s.checkpoint_every
        next_eval = start + s.eval_every
        if not self.progress["evaluations"] and (s.init_from or not s.bc_steps):
            self._evaluate(writer, start)                    # the policy we start from
        update_debt = 0.0
        losses: dict = {}
        while self.progress["steps"] < s.total_steps:
            if len(self.buffer) < self.cfg.learning_starts:
                action = self.rng.uniform(-1.0, 1.0, size=(n, agent.act_dim)).astype(np.float32)
            else:
                action = agent.act(obs)
            next_obs, rew, term, trunc, info = env.step(action)
            done = np.logical_or(term, trunc)
            executed = np.asarray(info.get("executed_action", action), dtype=np.float32)
            stored_next = np.array(next_obs, copy=True)
            if done.any():
                final = info["final_obs"]
                for i in np.flatnonzero(done):
                    stored_next[i] = final[i]
            # Algorithm 1 stores Phase 1 transitions only; envs without phases store every row.
            keep = np.asarray(info.get("learn_mask", np.ones(n, bool)), dtype=bool)
            kept = int(keep.sum())
            if kept:
                self.buffer.add(obs[keep], executed[keep], rew[keep], stored_next[keep], term[keep], trunc[keep],
                                focus=self._in_void(obs[keep]))
            self.stats.add(rew, done, info)
            obs = next_obs
            self.progress["steps"] += kept
            self.progress["env_steps"] = self.progress.get("env_steps", 0) + n
            bar.update(kept)

            if (s.bc_steps and not s.init_from and not self.progress.get("bc_done")
                    and len(self.buffer) >= self.cfg.learning_starts):
                states = self.buffer.data["obs"][: len(self.buffer)]
                self.progress["bc_mse"] = warm_start_on_hint(agent, states, s.bc_steps, seed=s.seed)
                self.progress["bc_done"] = True
                self._evaluate(writer, self.progress["steps"])       # the warm-started policy
            if len(self.buffer) >= self.cfg.learning_starts:
                update_debt += kept * self.cfg.updates_per_step
                while update_debt >= 1.0:
                    losses = agent.update(self._anchored(self.buffer.sample(self.cfg.batch_size,
                                                                            self.cfg.void_fraction)))
                    self.progress["updates"] += 1
                    update_debt -= 1.0

            step = self.progress["steps"]
            if step >= next_log:
                next_log += s.log_every
                self._log(writer, step, losses, info)
                bar.set_postfix({k: f"{v:.2f}" for k, v in self.stats.recent().items()})
            if step >= next_eval:
                next_eval += s.eval_every
                self._evaluate(writer, step)
            if step >= next_ckpt or step >= s.total_steps:
                next_ckpt += s.checkpoint_every
                self.progress["wall_time_s"] = wall0 + time.perf_counter() - t0
                self.save()
        bar.close()
        writer.close()
        self.env.close()
        self.progress["wall_time_s"] = wall0 + time.perf_counter() - t0
        self.save()
        self.export_policy(self.out / "policy.pt")
        return {"steps": self.progress["steps"], "updates": self.progress["updates"],
                "wall_time_s": self.progress["wall_time_s"], "recent": self.stats.recent(),
                "evaluations": self.progress["evaluations"]}

    def _evaluate(self, writer, step: int) -> None:
        """Evaluate the policy; keep it as the best if no earlier one did better."""
        if self.evaluate is None or self.settings.eval_episodes == 0:
            return
        result = self.evaluate(self.agent, self.settings.eval_episodes)
        result["steps"] = step
        self.progress["evaluations"].append(result)
        best = max((e.get("success_rate", -1) for e in self.progress["evaluations"][:-1]), default=-1)
        if result.get("success_rate", -1) >= best:
            self.export_policy(self.out / "policy_best.pt")
            self.agent.save(self.out / "agent_best.pt", steps=step)
        for k, v in result.items():
            if isinstance(v, (int, float)) and k != "steps":
                writer.add_scalar(f"eval/{k}", v, step)

    def _log(self, writer, step: int, losses: dict, info: dict) -> None:
        for k, v in losses.items():
            writer.add_scalar(f"loss/{k}", v, step)
        for k, v in self.stats.recent().items():
            writer.add_scalar(f"episode/{k}", v, step)
        for k, v in info.get("reward_terms", {}).items():
            writer.add_scalar(f"reward/{k}", float(np.mean(v)), step)
        if "rcbf_active" in info:
            writer.add_scalar("safety/rcbf_active", float(np.mean(info["rcbf_active"])), step)
