"""``gsl render``: fly one episode of a stage with a policy and write an mp4 (and a still) of it."""
from __future__ import annotations

import argparse
from pathlib import Path

NAME = "render"
HELP = "fly one episode with a policy and write a video (plume, obstacles, path drawn in)"


def random_policy(env, seed: int):
    """Uniform actions in [-1, 1]^3, seeded."""
    env.action_space.seed(seed)
    return lambda obs: env.action_space.sample()


# Policy registry: name -> factory(env: GSLEnv, seed: int) -> callable(obs) -> action.
# Other modules extend it (e.g. POLICIES["sac"] = ...) before `gsl render` runs.
POLICIES = {"random": random_policy}


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--stage", type=int, choices=(1, 2, 3), default=1, help="curriculum stage")
    parser.add_argument("--policy", default="random", help=f"policy: one of {sorted(POLICIES)}")
    parser.add_argument("--seconds", type=float, default=20.0, help="simulated seconds to fly (0.1 s per step)")
    parser.add_argument("--out", type=Path, default=Path("media/episode.mp4"), help="the mp4 to write")
    parser.add_argument("--camera", default="chase", choices=("chase", "top", "overview"), help="camera")
    parser.add_argument("--width", type=int, default=640, help="frame width [px]")
    parser.add_argument("--height", type=int, default=480, help="frame height [px]")
    parser.add_argument("--seed", type=int, default=0, help="episode seed")
    parser.add_argument("--vehicle", choices=("kinematic", "quadrotor"), default="kinematic", help="vehicle")
    parser.add_argument("--warmup", type=float, default=0.0,
                        help="seconds the plume runs before the drone starts (so a plume is visible)")
    parser.add_argument("--still", type=Path, default=None, help="also write the last frame as a png")
    parser.add_argument("--still-camera", default=None, choices=("chase", "top", "overview"),
                        help="camera of the still (default: --camera)")


def run(args) -> int:
    import imageio.v2 as imageio

    from ..envs.gsl_env import GSLEnv
    from ..render import record_episode, render_frame, write_video

    if args.policy not in POLICIES:
        raise SystemExit(f"--policy {args.policy!r} is not one of {sorted(POLICIES)}")
    if args.seconds <= 0:
        raise SystemExit(f"--seconds {args.seconds!r} must be > 0")
    warmup = int(round(args.warmup / 0.1))
    env = GSLEnv(f"stage{args.stage}", render_mode="rgb_array", camera=args.camera, width=args.width,
                 height=args.height, vehicle=args.vehicle, task_config={"plume_warmup_steps": warmup})
    policy = POLICIES[args.policy](env, args.seed)
    steps = int(round(args.seconds / env.dm_env.control_timestep()))
    frames = record_episode(env, policy, steps, camera=args.camera, width=args.width, height=args.height,
                            seed=args.seed, progress=True)
    write_video(frames, args.out, fps=env.metadata["render_fps"])
    print(f"wrote {args.out} ({len(frames)} frames, outcome {env.task.outcome})")
    if args.still is not None:
        still = render_frame(env, args.still_camera or args.camera, args.width, args.height)
        args.still.parent.mkdir(parents=True, exist_ok=True)
        imageio.imwrite(args.still, still)
        print(f"wrote {args.still}")
    env.close()
    return 0
