"""``gsl bench rcbf``: QPs per second of the safety filter, Eq. (rcbf_qp), for W worlds.

Each world flies a kinematic drone at v_max through 5 spheres towards random targets (the filter
in the loop, as in an episode). Variants: ProxSuite serial (one QP per world, warm-started),
ProxSuite parallel (``solve_in_parallel`` over a BatchQP), serial cold start, and the closed-form
projection on single-constraint problems.
"""
from __future__ import annotations

import argparse
import dataclasses
import time

import numpy as np

NAME = "rcbf"
HELP = "QPs per second of the RCBF safety filter (ProxSuite serial / parallel / closed form)"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--worlds", default="1,16,256", help="comma-separated world counts W")
    parser.add_argument("--steps", type=int, default=200, help="control steps per run")
    parser.add_argument("--obstacles", type=int, default=5, help="spheres per world")
    parser.add_argument("--seed", type=int, default=0)


def scene(rng, w: int, k: int):
    """Spheres (radius 5-12 m) in the 256x128 m domain, starts outside every margin, in the band."""
    obs = np.zeros((w, k, 4))
    obs[..., 0] = rng.uniform(20, 236, (w, k))
    obs[..., 1] = rng.uniform(20, 108, (w, k))
    obs[..., 2] = rng.uniform(10, 45, (w, k))
    obs[..., 3] = rng.uniform(5, 12, (w, k))
    r = np.zeros((w, 3))
    for i in range(w):
        while True:
            p = rng.uniform([0, 0, 5], [256, 128, 59])
            if np.all(np.linalg.norm(obs[i, :, :3] - p, axis=1) - obs[i, :, 3] > 4.0):
                r[i] = p
                break
    return obs, np.full(w, k), r


def fly(make_filter, w: int, k: int, steps: int, seed: int, workload: str) -> dict:
    """Closed loop at v_max, timing every filter call. workload 'free': towards random targets
    (the solver runs near obstacles only); 'contact': each drone starts 3 m outside the margin of
    sphere 0 and pushes into it (the solver runs nearly every step)."""
    from ..config import RCBFConfig

    cfg = RCBFConfig()
    rng = np.random.default_rng(seed)
    obs, counts, r = scene(rng, w, k)
    target = rng.uniform([0, 0, 4], [256, 128, 60], (w, 3))
    if workload == "contact":
        n = rng.normal(size=(w, 3))
        n[:, 2] = np.abs(n[:, 2])
        n /= np.linalg.norm(n, axis=1, keepdims=True)
        r = obs[:, 0, :3] + (obs[:, 0, 3] + cfg.delta_s + 3.0)[:, None] * n
        target = obs[:, 0, :3] + rng.uniform(-3, 3, (w, 3))
    f = make_filter(w)
    elapsed, solved, iters = 0.0, 0, 0
    for _ in range(steps):
        d = target - r
        dist = np.linalg.norm(d, axis=1, keepdims=True)
        reached = (dist[:, 0] < 5.0) & (workload == "free")
        target[reached] = rng.uniform([0, 0, 4], [256, 128, 60], (int(reached.sum()), 3))
        u = cfg.v_max * d / np.maximum(dist, 1e-9)
        t0 = time.perf_counter()
        u_safe, info = f.filter(u, r, obs, counts)
        elapsed += time.perf_counter() - t0
        solved += int((info["iterations"] > 0).sum())
        iters += int(info["iterations"].sum())
        r = r + cfg.dt * u_safe
    # qps_per_s: QPs that went to ProxSuite per second of filter time (fast-path worlds included in
    # the time); world_step_us: filter time per world and step, the number a rollout pays.
    return {"step_ms": 1e3 * elapsed / steps, "world_step_us": 1e6 * elapsed / (steps * w),
            "world_steps_per_s": steps * w / elapsed, "solver_fraction": solved / (steps * w),
            "qps_per_s": solved / elapsed if solved else None,
            "mean_iterations": iters / solved if solved else 0.0}


def closed_form_vs_qp(n: int, seed: int) -> dict:
    """n single-constraint problems: the closed-form projection vs the ProxSuite filter."""
    from ..config import RCBFConfig
    from ..safety import RCBF, barriers, closed_form_single, margins

    cfg = RCBFConfig(speed_box=False)
    rng = np.random.default_rng(seed)
    c = np.array([128.0, 64.0, 30.0])
    nrm = rng.normal(size=(n, 3))
    nrm /= np.linalg.norm(nrm, axis=1, keepdims=True)
    rad = rng.uniform(5, 12, n)
    r = c + (rad + rng.uniform(0.5, 4.0, n))[:, None] * nrm
    u = -cfg.v_max * nrm
    obs = np.concatenate([np.tile(c, (n, 1)), rad[:, None]], axis=1)[:, None, :]
    counts = np.ones(n, dtype=int)
    t0 = time.perf_counter()
    h, grad, _ = barriers(r, obs, counts, cfg)
    rhs = -cfg.gamma_b * (h[:, 0] - margins(1, cfg)[0]) + cfg.d_max
    u_s = closed_form_single(u, grad[:, 0], rhs)
    t_closed = time.perf_counter() - t0
    f = RCBF(cfg, n)
    t0 = time.perf_counter()
    u_safe, _ = f.filter(u, r, obs, counts)
    t_qp = time.perf_counter() - t0
    return {"problems": n, "closed_form_qps_per_s": n / t_closed, "proxsuite_qps_per_s": n / t_qp,
            "max_abs_difference": float(np.abs(u_safe - u - u_s).max())}


def run(args) -> dict:
    from tqdm import tqdm

    from ..config import RCBFConfig
    from ..safety import RCBF

    base = RCBFConfig()
    variants = {
        "serial_warm": dataclasses.replace(base, backend="serial"),
        "parallel_warm": dataclasses.replace(base, backend="parallel"),
        "serial_cold": dataclasses.replace(base, backend="serial", warm_start=False),
    }
    worlds = [int(v) for v in str(args.worlds).split(",")]
    out = {"obstacles": args.obstacles, "steps": args.steps, "results": {}}
    jobs = [(w, name) for w in worlds for name in variants]
    for w, name in tqdm(jobs, desc="rcbf bench"):
        cfg = variants[name]
        for workload in ("free", "contact"):
            res = fly(lambda n, cfg=cfg: RCBF(cfg, n), w, args.obstacles, args.steps, args.seed, workload)
            out["results"].setdefault(workload, {}).setdefault(f"W={w}", {})[name] = res
    out["closed_form_single"] = closed_form_vs_qp(2000, args.seed)
    return out
