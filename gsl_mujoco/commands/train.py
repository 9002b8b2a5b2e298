"""``gsl train``: the residual SAC agent on one curriculum stage, or all three (paper IV-D)."""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from . import add_set_argument, autonomy_overrides

NAME = "train"
HELP = "train the residual SAC agent (one stage, or --curriculum for stages 1-3); resumable"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--stage", type=int, choices=(1, 2, 3), default=1)
    parser.add_argument("--curriculum", action="store_true",
                        help="train stages 1, 2, 3 in turn, each initialised from the previous stage's "
                             "best evaluated agent (agent_best.pt; its final one without evaluations)")
    parser.add_argument("--out", type=Path, default=Path("runs/train"), help="run folder")
    parser.add_argument("--resume", action="store_true", help="continue the run in --out")
    parser.add_argument("--init-from", type=Path, default=None, help="checkpoint to start from")
    parser.add_argument("--total-steps", type=int, default=200_000, help="transitions per stage")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--device", default="cpu", help="cpu or cuda (networks and plume)")
    parser.add_argument("--vehicle", choices=("kinematic", "quadrotor"), default="kinematic")
    parser.add_argument("--plumes", type=int, default=4, help="plume worlds simulated at once")
    parser.add_argument("--drones-per-plume", type=int, default=4, help="drones sharing each plume world")
    parser.add_argument("--workers", type=int, default=1, help="processes stepping the plume worlds")
    parser.add_argument("--eval-every", type=int, default=50_000)
    parser.add_argument("--eval-episodes", type=int, default=8)
    parser.add_argument("--eval-action", choices=("sample", "mean"), default="sample",
                        help="how the policy acts in the evaluations (see gsl eval --action)")
    parser.add_argument("--eval-drones-per-plume", type=int, default=4,
                        help="evaluation episodes sharing one plume world (cheaper; 1: the paper's setting)")
    parser.add_argument("--checkpoint-every", type=int, default=10_000)
    parser.add_argument("--learning-starts", type=int, default=None, help="override SACConfig.learning_starts")
    parser.add_argument("--updates-per-step", type=float, default=None,
                        help="override SACConfig.updates_per_step (gradient updates per stored transition)")
    parser.add_argument("--hidden", type=int, default=None, help="override the hidden width of both layers")
    parser.add_argument("--critic-warmup", type=int, default=None,
                        help="override SACConfig.critic_warmup (updates before the actor moves)")
    parser.add_argument("--void-fraction", type=float, default=None,
                        help="override SACConfig.void_fraction: share of each minibatch drawn from transitions "
                             "in a plume void (n_void >= n_0; ours; default 0, uniform replay)")
    parser.add_argument("--anchor-weight", type=float, default=None,
                        help="override SACConfig.anchor_weight: weight of a behaviour-cloning term that keeps the "
                             "actor's mean on the planner's command outside plume voids (ours; default 0)")
    parser.add_argument("--bc-steps", type=int, default=2000,
                        help="behaviour-cloning steps on the planner's command before SAC (ours; 0: off; "
                             "not with --init-from)")
    parser.add_argument("--threads", type=int, default=1, help="torch CPU threads (Warp and numpy use the rest)")
    parser.add_argument("--report", action="store_true",
                        help="train nothing: write OUT/summary.json and OUT/curves.png from the run in --out")
    add_set_argument(parser, "training and its evaluations (recorded in settings.json)")
    parser.add_argument("--no-progress", action="store_true")


def train_stage(stage: int, args, out: Path, init_from: Path | None) -> dict:
    from gsl_mujoco.agents.evaluate import run_episodes, summarize
    from gsl_mujoco.agents.policies import actor_policy
    from gsl_mujoco.agents.train import Trainer, TrainSettings
    from gsl_mujoco.envs.vector import GSLVectorEnv

    name = f"stage{stage}"
    overrides = autonomy_overrides(args)
    sac = {k: v for k, v in (("learning_starts", args.learning_starts), ("updates_per_step", args.updates_per_step),
                             ("hidden", (args.hidden, args.hidden) if args.hidden else None),
                             ("critic_warmup", args.critic_warmup), ("void_fraction", args.void_fraction),
                             ("anchor_weight", args.anchor_weight))
           if v is not None}
    settings = TrainSettings(out=str(out), total_steps=args.total_steps, seed=args.seed, device=args.device,
                             eval_every=args.eval_every, eval_episodes=args.eval_episodes,
                             checkpoint_every=args.checkpoint_every, label=name, bc_steps=args.bc_steps,
                             init_from=str(init_from) if init_from else None, sac=sac,
                             autonomy_overrides=overrides)
    stack = {"autonomy_overrides": overrides}

    def make_env(seed):
        return GSLVectorEnv(name, num_plumes=args.plumes, drones_per_plume=args.drones_per_plume,
                            vehicle=args.vehicle, device=args.device, seed=seed, workers=args.workers, **stack)

    def evaluate(agent, episodes):
        policy = actor_policy(agent.actor, args.eval_action, 10_000 + args.seed, agent.device)
        s = summarize(run_episodes("sac", name, episodes, seed=10_000 + args.seed, vehicle=args.vehicle,
                                   batch=episodes, device=args.device, progress=False, policy=policy,
                                   drones_per_plume=args.eval_drones_per_plume, mission_kwargs=stack))
        return {k: v for k, v in s.items() if isinstance(v, (int, float))}

    trainer = Trainer(settings, make_env, evaluate, resume=args.resume and (out / "checkpoint.pt").is_file())
    return trainer.run(progress_bar=not args.no_progress)


def write_report(out: Path) -> tuple:
    """summary.json (settings, hardware, wall time, episodes, evaluations per stage) and curves.png."""
    from gsl_mujoco.agents.curves import plot_curves, summarize_runs
    from gsl_mujoco.atomic import atomic_write_json

    summary = summarize_runs(out)
    atomic_write_json(out / "summary.json", summary)
    return out / "summary.json", plot_curves(summary, out / "curves.png")


def run(args) -> int:
    import torch

    if args.report:
        print("wrote", *write_report(args.out))
        return 0

    if args.eval_drones_per_plume < 1 or args.eval_episodes % args.eval_drones_per_plume:
        print(f"--eval-episodes = {args.eval_episodes} must be a multiple of --eval-drones-per-plume = "
              f"{args.eval_drones_per_plume} (>= 1)", file=sys.stderr)
        return 2
    torch.set_num_threads(max(1, args.threads))
    stages = (1, 2, 3) if args.curriculum else (args.stage,)
    init = args.init_from
    results = {}
    for stage in stages:
        out = args.out / f"stage{stage}" if args.curriculum else args.out
        results[f"stage{stage}"] = train_stage(stage, args, out, init)
        best = out / "agent_best.pt"
        init = best if best.is_file() else out / "checkpoint.pt"
        print(f"stage{stage}: {json.dumps(results[f'stage{stage}']['recent'])} -> {out}/policy.pt "
              f"(best evaluated: {out}/policy_best.pt)", file=sys.stderr)
    print("wrote", *write_report(args.out), file=sys.stderr)
    return 0
