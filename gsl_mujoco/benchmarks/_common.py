"""Helpers shared by the benchmarks."""
from __future__ import annotations

import argparse
import cProfile
import pstats
import time

import numpy as np


def int_list(text: str) -> list:
    """argparse type of the comma-list options (--nworld 1,16,64): integers >= 1, at least one."""
    try:
        values = [int(v) for v in str(text).split(",") if v.strip()]
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a comma list of integers, e.g. 1,16,64") from None
    if not values or min(values) < 1:
        raise argparse.ArgumentTypeError(f"{text!r}: give one or more integers >= 1, e.g. 1,16,64")
    return values


def sor_solver(text: str) -> tuple:
    """argparse type of the SOR solver options: BLOCKxCLUSTER (e.g. 512x8), threads per block and blocks
    per cluster of the cluster that solves a plume world (WindField checks the ranges)."""
    try:
        block, cluster = (int(v) for v in str(text).lower().split("x"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not BLOCKxCLUSTER, e.g. 512x8") from None
    return block, cluster


def sor_solvers(text: str) -> list:
    """argparse type of a comma list of sor_solver entries (512x8,1024x4); [] for ''."""
    return [sor_solver(v) for v in str(text).split(",") if v.strip()]


def int_list_or_none(text: str) -> list:
    """int_list, or [] for '' (an option that can be skipped)."""
    return int_list(text) if str(text).strip() else []


def hotspots(profile: cProfile.Profile, steps: int, top: int) -> list:
    """The `top` functions by own time of a profiled run: name, place, calls and ms per step (own and
    including callees), e.g. to find the host-side cost of a block on a GPU machine."""
    stats = pstats.Stats(profile).stats
    rows = sorted(stats.items(), key=lambda kv: -kv[1][2])[:top]
    return [{"function": name, "where": f"{file}:{line}", "calls_per_step": calls / steps,
             "own_ms_per_step": 1e3 * own / steps, "cumulative_ms_per_step": 1e3 * cum / steps}
            for (file, line, name), (_, calls, own, cum, _) in rows]


def run_mission(mission, steps: int, warmup: int, policy=None, seed: int = 0, top: int = 0) -> dict:
    """Step a Mission `warmup` steps, then time `steps` steps; per-block ms per step from its timer;
    with top > 0 the timed steps also run under cProfile and the result lists its `top` hotspots."""
    rng = np.random.default_rng(seed)
    W = mission.nworld
    obs = mission.reset()
    act = policy or (lambda o: rng.uniform(-1.0, 1.0, size=(W, 3)))
    for _ in range(warmup):
        obs = mission.step(act(obs))[0]
    mission.timer.reset()
    tracking = 0
    profile = cProfile.Profile() if top > 0 else None
    t0 = time.perf_counter()
    if profile is not None:
        profile.enable()
    for _ in range(steps):
        with mission.timer("policy"):
            a = act(obs)
        obs, _, _, _, info = mission.step(a)
        tracking += int((info["phase"] == 1).sum())
    if profile is not None:
        profile.disable()
    wall = time.perf_counter() - t0
    blocks = mission.timer.ms_per_step(steps)
    blocks["other"] = max(0.0, 1e3 * wall / steps - sum(blocks.values()))
    out = {"worlds": W, "steps": steps, "wall_s": wall, "mission_steps_per_s": steps / wall,
           "agent_steps_per_s": steps * W / wall, "phase1_fraction": tracking / (steps * W),
           "ms_per_step": blocks,
           "share": {k: v / (1e3 * wall / steps) for k, v in blocks.items()}}
    # what the rest of the loop (autonomy, vehicle, policy, bookkeeping) costs per drone: the ceiling of
    # this process if the plume were free
    rest = 1e3 * wall / steps - blocks.get("plume", 0.0)
    out["ms_per_agent_step_outside_plume"] = rest / W
    out["agent_steps_per_s_if_plume_free"] = 1e3 * W / rest if rest > 0 else None
    if profile is not None:
        out["hotspots"] = hotspots(profile, steps, top)
    return out
