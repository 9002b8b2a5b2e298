"""The methods that can fly a mission: the paper's two baselines and the residual SAC agent.

A method is the onboard configuration (``gsl_mujoco.autonomy.METHODS``) plus a policy that maps the
15-D states (W,15) to actions (W,3) in [-1,1]. The baselines ignore the action (omega_act = 0):

  emgr         Table I "MLE+EMGR"          Phase 0, then the EMGR planner through the RCBF
  emgr-pf-kl   Table I "MLE+EMGR+PF+KL"    the same with the PF fused in by the KL detector
  sac          Table I "Stage N"           the residual SAC policy blended by the meta-supervisor
  hint         the sac stack flown by the planner's own command, recovered from the state's EMGR
               hint (see planner_command): what the behaviour-cloning warm start fits, so it
               tells what the learned residual adds (an ablation of ours, not a Table I row)
  random       the sac stack with uniformly random actions (a sanity floor)

The SAC policy acts by sampling its squashed Gaussian (``action="sample"``, seeded: the default,
because the mean action tanh(mu) can lock into a loop that the stagnation override hands back to it:
on 16 Stage 2 episodes one policy reached 88% sampled vs 56% with its mean) or by its mean
(``action="mean"``, the usual SAC evaluation).
"""
from __future__ import annotations

from pathlib import Path
from typing import Callable

import numpy as np

from gsl_mujoco.config import ConfigError, SACConfig

CHECKPOINT_DIR = Path(__file__).resolve().parent / "checkpoints"
METHOD_NAMES = ("emgr", "emgr-pf-kl", "sac", "hint", "random")
ACTION_MODES = ("sample", "mean")
ONBOARD_METHOD = {"emgr": "emgr", "emgr-pf-kl": "emgr-pf-kl", "sac": "sac", "hint": "sac", "random": "sac"}

Policy = Callable[[np.ndarray], np.ndarray]


def shipped_policy_path(stage: str) -> Path:
    """The trained policy shipped for a stage ('stage1'..'stage3')."""
    return CHECKPOINT_DIR / f"{stage}.pt"


def policy_path(stage: str, policy_file=None) -> Path:
    """The policy file a SAC method loads: `policy_file`, else the one shipped for the stage."""
    return Path(policy_file) if policy_file else shipped_policy_path(stage)


def _read_policy_file(path, device: str = "cpu") -> dict:
    import torch

    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"policy file {path} does not exist (train one with `gsl train`, or pass "
                                f"--policy-file); shipped policies: {sorted(p.name for p in CHECKPOINT_DIR.glob('*.pt'))}")
    return torch.load(path, map_location=device, weights_only=True)


def policy_constants(path) -> dict:
    """The onboard constants a policy file was trained with: the `--set` overrides of its training run
    (AutonomyConfig fields, e.g. {"supervisor.d_sigma": 30.0}); {} for the defaults and for files
    written before policies carried them. A SAC policy flies with them unless ``--set`` says otherwise."""
    return dict(_read_policy_file(path).get("autonomy_overrides", {}))


def load_actor(path, device: str = "cpu"):
    """The actor of a policy file written by Trainer.export_policy."""
    from .sac import Actor

    blob = _read_policy_file(path, device)
    cfg = SACConfig(**{k: tuple(v) if isinstance(v, list) else v for k, v in blob["sac"].items()})
    actor = Actor(blob["obs_dim"], blob["act_dim"], cfg).to(device)
    actor.load_state_dict(blob["actor"])
    actor.eval()
    return actor


def make_policy(method: str, stage: str = "stage1", policy_file=None, seed: int = 0,
                device: str = "cpu", action: str = "sample") -> Policy:
    """The action function of a method (see the module docstring)."""
    if method not in METHOD_NAMES:
        raise ConfigError(f"method = {method!r} is not one of {list(METHOD_NAMES)}")
    if action not in ACTION_MODES:
        raise ConfigError(f"action = {action!r} is not one of {list(ACTION_MODES)}")
    if method in ("emgr", "emgr-pf-kl"):
        return lambda obs: np.zeros((len(obs), 3), np.float32)
    if method == "hint":
        return hint_policy
    if method == "random":
        rng = np.random.default_rng(seed)
        return lambda obs: rng.uniform(-1.0, 1.0, size=(len(obs), 3)).astype(np.float32)
    return actor_policy(load_actor(policy_path(stage, policy_file), device), action, seed, device)


def planner_command(states, cfg=None):
    """The planner's own command v_emgr / v_max (W,3), recovered from the states (W,15) (a torch
    tensor or a numpy array; the result has the same type): Eq. (emgr_hint) attenuates it by
    exp(-[D_KL - delta_h]^+), and D_KL is the state's entry d_kl times D_max (exact while
    D_KL < D_max; clipped to [-1, 1])."""
    from gsl_mujoco.config import StateConfig
    from gsl_mujoco.state import STATE_NAMES

    cfg = cfg or StateConfig()
    i, k = STATE_NAMES.index("v_emgr_x"), STATE_NAMES.index("d_kl")
    excess = (states[:, k:k + 1] * cfg.d_max - cfg.delta_h).clip(min=0.0)
    gain = np.exp(excess) if isinstance(states, np.ndarray) else excess.exp()
    return (states[:, i:i + 3] * gain).clip(-1.0, 1.0)


def void_states(states: np.ndarray, n_0: int, n_max: int) -> np.ndarray:
    """Which states (W,15) lie in a void where the supervisor starts to hand over authority: steps
    since the last detection n_void >= n_0 (Eq. w_void), read from the state's n_void / n_max (exact
    up to n_max). -> (W,) bool."""
    from gsl_mujoco.state import STATE_NAMES

    return np.asarray(states)[:, STATE_NAMES.index("n_void")] * float(n_max) >= float(n_0) - 1e-3


def hint_policy(obs: np.ndarray) -> np.ndarray:
    """The `hint` method: act with the planner's command (planner_command)."""
    return planner_command(np.asarray(obs, dtype=np.float32)).astype(np.float32)


def actor_policy(actor, action: str = "sample", seed: int = 0, device: str = "cpu") -> Policy:
    """States (W,15) -> actions (W,3) of an actor: sampled from its own seeded stream, or its mean."""
    import torch

    generator = torch.Generator(device=device).manual_seed(int(seed))

    def act(obs: np.ndarray) -> np.ndarray:
        x = torch.as_tensor(obs, dtype=torch.float32, device=device)
        with torch.no_grad():
            a = actor.sample(x, generator=generator)[0] if action == "sample" else actor.deterministic(x)
        return a.cpu().numpy()

    return act
