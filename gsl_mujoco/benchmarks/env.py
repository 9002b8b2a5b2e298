"""``gsl bench env``: control steps per second of each task (plume included, random actions) for
the kinematic and the quadrotor vehicle, and frames per second of rendering. Target: >= 30 control
steps/s for one world with the quadrotor."""
from __future__ import annotations

import argparse
import time

NAME = "env"
HELP = "env steps/s per task and vehicle (plume included) and render frames/s"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--steps", type=int, default=200, help="timed control steps per (task, vehicle)")
    parser.add_argument("--frames", type=int, default=20, help="timed frames per resolution")
    parser.add_argument("--device", default="cpu", help="Warp device of the plume")
    parser.add_argument("--tasks", nargs="+", default=["stage1", "stage2", "stage3"], help="tasks to time")
    parser.add_argument("--vehicles", nargs="+", default=["kinematic", "quadrotor"], help="vehicles to time")


def _time_steps(env, steps: int, seed: int) -> dict:
    import numpy as np

    rng = np.random.default_rng(seed)
    env.reset()
    env.step(rng.uniform(-1, 1, 3))             # first step outside the clock (kernel loads)
    t0 = time.perf_counter()
    done = 0
    while done < steps:
        ts = env.step(rng.uniform(-1, 1, 3))
        done += 1
        if ts.last():
            env.reset()
    dt = time.perf_counter() - t0
    return {"steps": done, "seconds": dt, "steps_per_s": done / dt}


def run(args) -> dict:
    from ..render import render_frame
    from ..tasks import gsl

    result = {"device": args.device, "nworld": 1, "steps": {}, "render_fps": {}}
    for task in args.tasks:
        for vehicle in args.vehicles:
            env = gsl.make(task, random=0, vehicle=vehicle, device=args.device)
            result["steps"][f"{task}/{vehicle}"] = _time_steps(env, args.steps, 0)
    env = gsl.make("stage1", random=0, device=args.device, task_config={"plume_warmup_steps": 300})
    env.reset()
    for width, height in ((320, 240), (640, 480)):
        render_frame(env, "chase", width, height)   # context creation outside the clock
        t0 = time.perf_counter()
        for _ in range(args.frames):
            render_frame(env, "chase", width, height)
        result["render_fps"][f"{width}x{height}"] = args.frames / (time.perf_counter() - t0)
    quad = [v["steps_per_s"] for k, v in result["steps"].items() if k.endswith("/quadrotor")]
    if quad:
        result["target_quadrotor_steps_per_s"] = 30.0
        result["meets_target"] = min(quad) >= 30.0
    return result
