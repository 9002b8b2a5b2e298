"""``gsl bench plume``: speed of the plume world — puff concentration kernel vs numpy, wind solver
steps and phases, batched wind throughput, full control steps. Compile time is excluded (warm-up)."""
from __future__ import annotations

import argparse
import json
import statistics
import time

from ._common import int_list_or_none, sor_solvers

NAME = "plume"
HELP = "plume world speed: concentration kernel vs numpy, wind step and phases, control step"

WIND_WORLDS = 16           # nworld of the batched wind throughput measurement (brief)
NUMPY_POINTS = 8192        # numpy is timed on this many of the points (its rate does not depend on P)
SKIP_SAMPLE = 4096         # points used to measure the fraction of puff terms the kernel's cutoff skips
STEPS_PER_REPEAT = 10      # fluid steps per replay of the graphed throughput measurement
# bytes per cell and SOR iteration that a sweep of the GPU layout must move at least: both half-sweeps
# read the other colour's p, and their own p, b, 1/diag and FLUID bits, and write their own p
# (2 x (2 + 2 + 2 + 2 + 0.5 + 2) = 21 B; docs/ROOFLINE.md section 13)
SOR_BYTES_PER_CELL = 21


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--device", default="cpu", help="Warp device: cpu or cuda")
    parser.add_argument("--puffs", type=int, default=2048, help="active puffs per world")
    parser.add_argument("--points", type=int, default=65536, help="query points per world")
    parser.add_argument("--repeats", type=int, default=5, help="timed repeats (median reported)")
    parser.add_argument("--graph-worlds", type=int_list_or_none, default="",
                        help="comma list of nworld for the fluid step replayed as one graph (CUDA graph on a "
                             "GPU): world-steps/s against the card's DRAM bound ('' skips)")
    parser.add_argument("--sor-solvers", type=sor_solvers, default="",
                        help="comma list of BLOCKxCLUSTER (e.g. 512x8,1024x4) to time each --graph-worlds run with: a "
                             "world's SOR solved by CLUSTER blocks of BLOCK threads (WindField.sor_block_threads, "
                             "sor_cluster_blocks; '': the defaults)")


def _median_ms(fn, repeats: int, sync) -> float:
    times = []
    for _ in range(repeats):
        sync()
        t = time.perf_counter()
        fn()
        sync()
        times.append(1e3 * (time.perf_counter() - t))
    return statistics.median(times)


def _plume_puffs(cfg, n: int, device: str):
    """A PuffSet holding n active puffs of a plume in uniform wind (released for real, n * tau_e s)."""
    import numpy as np

    from ..plume import PuffSet, UniformWind

    wind = UniformWind(cfg, 1, device)
    wind.reset([0], np.zeros((1, 0, 4)), [0], mean_speed=[1.5], direction=[0.0])
    puffs = PuffSet(cfg, 1, device)
    puffs.reset([0], [[20.0, 64.0, 2.0]])
    steps = int(round(n * cfg.release_interval / cfg.control_dt))
    for _ in range(steps):
        puffs.step(cfg.control_dt, wind)
    return puffs


def _open_wind(cfg, nworld: int, device: str, **kw):
    """A WindField of nworld worlds without obstacles, reset (WindField keywords: kw)."""
    import numpy as np

    from ..plume import WindField

    wind = WindField(cfg, nworld, device, **kw)
    wind.reset(np.arange(nworld), np.zeros((nworld, 0, 4)), np.zeros(nworld, int))
    return wind


def _open_plume(cfg, nworld: int, device: str, **kw):
    """A PlumeWorld of nworld worlds without obstacles, each source at (40, 64, 2) m, reset (kw:
    PlumeWorld keywords)."""
    import numpy as np

    from ..plume import PlumeWorld

    world = PlumeWorld(cfg, nworld, device, **kw)
    world.reset(np.arange(nworld), np.tile([40.0, 64.0, 2.0], (nworld, 1)), np.zeros((nworld, 0, 4)),
                np.zeros(nworld, int))
    return world


def _graph_wind(cfg, nworld: int, device: str, repeats: int, sync, solver: tuple | None = None) -> dict:
    """Median ms of `STEPS_PER_REPEAT` fluid steps of `nworld` worlds replayed from one captured graph,
    and of their SOR solves alone (GPU layout), with the bandwidth the solves reached on their
    SOR_BYTES_PER_CELL (docs/ROOFLINE.md section 13); solver: WindField's (sor_block_threads,
    sor_cluster_blocks) (None: the defaults)."""
    import warp as wp

    kw = {} if solver is None else {"sor_block_threads": solver[0], "sor_cluster_blocks": solver[1]}
    wind = _open_wind(cfg, nworld, device, **kw)
    wind.step()                                        # kernels loaded before the capture
    out = {"worlds": nworld, "sor_block_threads": wind.sor_block_threads, "sor_cluster_blocks": wind.sor_cluster_blocks}
    for key, one_step in (("ms_per_step", wind.step), ("sor_ms_per_step", lambda: wind._sor_solve(cfg.sor_iterations))):
        with wp.ScopedCapture(device=device) as capture:
            for _ in range(STEPS_PER_REPEAT):
                one_step()
        out[key] = _median_ms(lambda: wp.capture_launch(capture.graph), repeats, sync) / STEPS_PER_REPEAT
    cells = nworld * cfg.grid[0] * cfg.grid[1] * cfg.grid[2]
    out["world_steps_per_s"] = nworld / (out["ms_per_step"] * 1e-3)
    out["sor_GB_per_s"] = cells * SOR_BYTES_PER_CELL * cfg.sor_iterations / (out["sor_ms_per_step"] * 1e6)
    return out


def _threaded_control_step(cfg, nworld: int, repeats: int) -> dict:
    """Median ms of a control step of nworld plume worlds with their fluid steps in one thread and in
    cpu_threads() threads, the two worlds stepped alternately (so that the machine's drift hits both)."""
    from ..plume.world import cpu_threads

    counts = sorted({1, cpu_threads()})
    worlds = {}
    for n in counts:
        world = _open_plume(cfg, nworld, "cpu", threads=n)
        for _ in range(3):                            # kernels loaded, graphs captured
            world.step()
        worlds[n] = world
    times = {n: [] for n in counts}
    for _ in range(max(repeats, 3) * 4):
        for n, world in worlds.items():
            t = time.perf_counter()
            world.step()
            times[n].append(1e3 * (time.perf_counter() - t))
    return {"worlds": nworld, "ms_per_step": {str(n): statistics.median(v) for n, v in times.items()}}


def run(args) -> dict:
    import numpy as np
    import warp as wp

    from ..config import ConfigError, PlumeConfig
    from ..plume import concentration
    from ..plume.puffs import EXP_CUTOFF
    from ..warp_util import resolve_device

    if args.puffs < 1 or args.points < 1 or args.repeats < 1:
        raise ConfigError(f"--puffs {args.puffs}, --points {args.points}, --repeats {args.repeats} "
                          f"must all be >= 1")
    device = resolve_device(args.device)
    sync = lambda: wp.synchronize_device(device)  # noqa: E731
    rng = np.random.default_rng(0)
    out = {"device": device, "puffs": args.puffs, "points": args.points, "repeats": args.repeats}

    # --- concentration: Warp kernel vs vectorised float64 numpy, same puffs and points ---
    cfg = PlumeConfig(puff_capacity=args.puffs)
    puffs = _plume_puffs(cfg, args.puffs, device)
    snap = puffs.snapshot()
    lo, hi = snap["pos"].min(0) - 2 * snap["sigma"].max(0), snap["pos"].max(0) + 2 * snap["sigma"].max(0)
    lo[2] = 0.0
    pts = rng.uniform(lo, hi, (1, args.points, 3)).astype(np.float32)   # queries over the plume's box
    dev_pts = wp.array(pts[0], dtype=wp.vec3, device=device).reshape((1, args.points))
    puffs.concentration(dev_pts)                                           # warm-up (compile)
    ms = _median_ms(lambda: puffs.concentration(dev_pts), args.repeats, sync)
    evals = args.puffs * args.points
    out["concentration_ms"] = ms
    out["puff_evals_per_s"] = evals / (ms * 1e-3)
    sub = pts[0, :min(NUMPY_POINTS, args.points)].astype(np.float64)
    np_ms = _median_ms(lambda: concentration(sub, snap["pos"], snap["sigma"], snap["mass"]),
                       max(1, min(args.repeats, 3)), lambda: None)
    out["numpy_puff_evals_per_s"] = args.puffs * len(sub) / (np_ms * 1e-3)
    out["speedup"] = out["puff_evals_per_s"] / out["numpy_puff_evals_per_s"]
    got = puffs.concentration(dev_pts)[0, :len(sub)]
    ref = concentration(sub, snap["pos"], snap["sigma"], snap["mass"])
    out["max_rel_error_vs_float64"] = float(np.abs(got - ref).max() / ref.max())
    d = sub[:SKIP_SAMPLE, None, :] - snap["pos"][None]
    e = (d ** 2 / (2 * snap["sigma"][None] ** 2)).sum(-1)
    out["cutoff_skipped_fraction"] = float((e >= EXP_CUTOFF).mean())

    # --- wind solver: one fluid step on the default 64x32x32 grid, nworld 1, and its phases ---
    pcfg = PlumeConfig()
    wind = _open_wind(pcfg, 1, device, profile=True)
    for _ in range(3):
        wind.step()
    phases = {}
    totals = []
    for _ in range(args.repeats):
        wind.step()
        for k, v in wind.last_timings.items():
            phases.setdefault(k, []).append(v)
        totals.append(wind.last_timings["total"])
    out["wind_step_ms"] = statistics.median(totals)
    out["wind_phase_ms"] = {k: statistics.median(v) for k, v in phases.items() if k != "total"}
    out["pressure_residual"] = float(wind.pressure_residual()[0])
    out["grid"] = list(pcfg.grid)

    # --- batched wind throughput ---
    many = _open_wind(pcfg, WIND_WORLDS, device)
    many.step()
    ms = _median_ms(many.step, args.repeats, sync)
    out["wind_world_steps_per_s"] = WIND_WORLDS / (ms * 1e-3)
    out["wind_worlds"] = WIND_WORLDS

    # --- the fluid step as one graph, per batch size (the rollout's path) ---
    out["graph_wind"] = [_graph_wind(pcfg, n, device, args.repeats, sync, solver)
                         for n in args.graph_worlds for solver in (args.sor_solvers or [None])]

    # --- CPU: the control step of WIND_WORLDS worlds in one thread vs one share per core, interleaved ---
    if device == "cpu":
        out["threaded_control_step"] = _threaded_control_step(pcfg, WIND_WORLDS, args.repeats)

    # --- full control step: source, puffs, fluid substeps ---
    world = _open_plume(pcfg, 1, device)
    for _ in range(20):                       # some puffs in flight, kernels compiled
        world.step()
    out["plume_control_step_ms"] = _median_ms(world.step, args.repeats, sync)
    return out


def main(argv=None) -> int:
    from ..commands.bench import machine_info

    parser = argparse.ArgumentParser(prog="bench/plume.py", description=HELP,
                                     formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    add_arguments(parser)
    result = run(parser.parse_args(argv))
    result.setdefault("host", machine_info())
    print(json.dumps(result, indent=2, sort_keys=True))
    return 0
