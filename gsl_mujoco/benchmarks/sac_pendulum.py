"""``gsl bench sac-pendulum``: does the SAC of agents/sac.py learn? Gymnasium Pendulum-v1 as a yardstick.

Trains on a few Pendulum envs stepped in lock-step (one batched act per step), evaluates the
deterministic policy tanh(mu) on 10 episodes at checkpoints, and reports the first checkpoint whose
mean return beats the threshold (-250; a random policy scores about -1200, a solved one about -150).
Pendulum has only time-outs (200 steps), which are stored as truncated, so every target bootstraps.
"""
from __future__ import annotations

import dataclasses
import time

NAME = "sac-pendulum"
HELP = "train the SAC on gymnasium Pendulum-v1 and report evaluation returns, steps to > -250, wall time"


def add_arguments(parser) -> None:
    parser.add_argument("--steps", type=int, default=15000, help="environment steps (all envs together)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--envs", type=int, default=4, help="Pendulum envs stepped together")
    parser.add_argument("--eval-every", type=int, default=1500, help="env steps between evaluations")
    parser.add_argument("--eval-episodes", type=int, default=10)
    parser.add_argument("--learning-starts", type=int, default=1000, help="random-action steps first")
    parser.add_argument("--threshold", type=float, default=-250.0)
    parser.add_argument("--device", default="cpu")
    parser.add_argument("--threads", type=int, default=1, help="torch CPU threads")


def evaluate(agent, episodes: int, seed: int) -> list:
    """Returns of `episodes` deterministic episodes, run as one batch of envs."""
    import gymnasium as gym
    import numpy as np

    envs = [gym.make("Pendulum-v1") for _ in range(episodes)]
    obs = np.stack([env.reset(seed=seed + i)[0] for i, env in enumerate(envs)])
    returns, done = np.zeros(episodes), np.zeros(episodes, bool)
    while not done.all():
        act = agent.act(obs, deterministic=True)
        for i, env in enumerate(envs):
            if done[i]:
                continue
            obs[i], r, term, trunc, _ = env.step(2.0 * act[i])
            returns[i] += r
            done[i] = term or trunc
    return returns.tolist()


def run(args) -> dict:
    import gymnasium as gym
    import numpy as np
    import torch
    from tqdm import tqdm

    from gsl_mujoco.agents.sac import ReplayBuffer, SACAgent
    from gsl_mujoco.config import SACConfig

    torch.set_num_threads(args.threads)
    cfg = SACConfig(learning_starts=args.learning_starts)
    n = args.envs
    envs = [gym.make("Pendulum-v1") for _ in range(n)]
    obs_dim, act_dim = envs[0].observation_space.shape[0], envs[0].action_space.shape[0]
    max_action = float(envs[0].action_space.high[0])     # 2 N m; the agent acts in [-1, 1]
    agent = SACAgent(obs_dim, act_dim, cfg, device=args.device, seed=args.seed)
    buffer = ReplayBuffer(obs_dim, act_dim, min(cfg.buffer_size, args.steps), device=args.device, seed=args.seed)
    rng = np.random.default_rng(args.seed)

    obs = np.stack([env.reset(seed=args.seed + i)[0] for i, env in enumerate(envs)])
    checkpoints, stats, credit, update_s = [], {}, 0.0, 0.0
    steps_to_threshold, next_eval = None, args.eval_every
    t0 = time.perf_counter()
    bar = tqdm(total=args.steps, desc="sac-pendulum", unit="step")
    for step in range(n, args.steps + 1, n):
        if len(buffer) < cfg.learning_starts:
            act = rng.uniform(-1.0, 1.0, (n, act_dim)).astype(np.float32)
        else:
            act = agent.act(obs)
        next_obs, rew = np.empty_like(obs), np.empty(n)
        term, trunc = np.zeros(n, bool), np.zeros(n, bool)
        for i, env in enumerate(envs):
            next_obs[i], rew[i], term[i], trunc[i], _ = env.step(max_action * act[i])
        buffer.add(obs, act, rew, next_obs, term, trunc)     # the executed action, scaled to [-1, 1]
        obs = next_obs.copy()
        for i, env in enumerate(envs):
            if term[i] or trunc[i]:
                obs[i] = env.reset()[0]
        if len(buffer) >= max(cfg.learning_starts, cfg.batch_size):
            credit += n * cfg.updates_per_step
            tu = time.perf_counter()
            while credit >= 1.0:
                stats = agent.update(buffer.sample(cfg.batch_size))
                credit -= 1.0
            update_s += time.perf_counter() - tu
        bar.update(n)
        if step >= next_eval or step + n > args.steps:
            next_eval += args.eval_every
            returns = evaluate(agent, args.eval_episodes, seed=10_000 + args.seed)
            mean = float(np.mean(returns))
            checkpoints.append({"step": step, "mean_return": mean, "std_return": float(np.std(returns)),
                                "eta": agent.eta, "entropy": stats.get("entropy"), "q_mean": stats.get("q_mean"),
                                "wall_s": time.perf_counter() - t0})
            bar.set_postfix(ret=f"{mean:.0f}")
            if steps_to_threshold is None and mean > args.threshold:
                steps_to_threshold = step
    bar.close()
    wall = time.perf_counter() - t0
    return {
        "benchmark": NAME, "env": "Pendulum-v1", "steps": args.steps, "envs": n, "seed": args.seed,
        "device": args.device, "torch_threads": args.threads, "eval_episodes": args.eval_episodes,
        "threshold": args.threshold, "steps_to_threshold": steps_to_threshold,
        "learned": steps_to_threshold is not None, "final_return": checkpoints[-1]["mean_return"],
        "wall_time_s": wall, "updates": agent.n_updates,
        "update_ms": 1e3 * update_s / max(agent.n_updates, 1), "checkpoints": checkpoints,
        "sac_config": dataclasses.asdict(cfg),
        "note": "timings taken on a shared, loaded CPU: provisional",
    }
