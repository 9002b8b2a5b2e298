"""``gsl bench rollout``: closed-loop agent steps per second of the batched rollout (plume + vehicle
+ autonomy + RCBF + a policy forward pass), the time share of each block, the memory per world,
and batched-vs-separate stepping of 16 worlds."""
from __future__ import annotations

import cProfile
import gc
import time

import numpy as np

from ._common import hotspots, int_list, int_list_or_none, sor_solver

NAME = "rollout"
HELP = "agent steps/s of the batched rollout per nworld and drones_per_plume, block shares, memory"


def add_arguments(parser) -> None:
    parser.add_argument("--device", default="cpu", help="cpu or cuda (plume and policy)")
    parser.add_argument("--nworld", type=int_list, default="1,4,16", help="comma list of plume-world counts")
    parser.add_argument("--drones-per-plume", type=int_list, default="1,8",
                        help="comma list of drones per plume world")
    parser.add_argument("--steps", type=int, default=100)
    parser.add_argument("--warmup", type=int, default=400,
                        help="untimed steps first; 400 leaves ~60%% of the drones tracking (Phase 1, where the "
                             "MLE, PF and W1 reward run), the state training runs in; with 40 few are")
    parser.add_argument("--stage", type=int, choices=(1, 2, 3), default=1)
    parser.add_argument("--vehicle", choices=("kinematic", "quadrotor"), default="kinematic")
    parser.add_argument("--compare", type=int, default=16,
                        help="worlds for the batched-vs-separate comparison (0: skip)")
    parser.add_argument("--forward-backend", choices=("numpy", "warp"), default="numpy",
                        help="the estimators' forward model (ForwardConfig.backend): numpy on the host, or "
                             "Warp kernels on --device")
    parser.add_argument("--plume-grid", type=int_list_or_none, default="", metavar="NX,NY,NZ",
                        help="the plume's grid instead of the stage's 64,32,32 (e.g. 16,8,8: the host's cost per "
                             "agent step at large --nworld on a CPU; its plume figures are then not the paper's)")
    parser.add_argument("--hotspots", type=int, default=0, metavar="N",
                        help="profile the timed steps of each run (cProfile) and list its N functions with the "
                             "most own time (slows the run; 0: off)")
    parser.add_argument("--overlap-plume", choices=("auto", "on", "off"), default="auto",
                        help="start the plume's next step before the autonomy (Mission.overlap_plume; auto: on a GPU "
                             "or with more than one core). The profiled runs charge the part of the plume's step the host did "
                             "not hide to the plume block; --overlap-compare measures the gain unprofiled")
    parser.add_argument("--overlap-compare", type=int, default=0, metavar="N",
                        help="unprofiled agent steps/s of N plume worlds (each --drones-per-plume) with the overlap "
                             "off and on, alternated twice (0: skip)")
    parser.add_argument("--sor-solver", type=sor_solver, default=None, metavar="BLOCKxCLUSTER",
                        help="GPU: a plume world's SOR solved by CLUSTER blocks of BLOCK threads (Mission.sor_solver; "
                             "default: wind_kernels' SOR_BLOCK_THREADS x SOR_CLUSTER_BLOCKS)")
    parser.add_argument("--workers", type=int_list_or_none, default="1,2",
                        help="process counts to compare on the vector env, with the largest --nworld plume "
                             "worlds and each --drones-per-plume ('' skips)")


def policy_forward(device: str, nworld: int, seed: int = 0):
    """The SAC actor's deterministic forward pass on `device` (random weights drawn from `seed`, so
    that runs repeat: cost, not skill)."""
    import torch

    from gsl_mujoco.agents.sac import Actor
    from gsl_mujoco.config import SACConfig

    with torch.random.fork_rng(devices=[]):                  # leaves the caller's torch RNG as it was
        torch.manual_seed(seed)
        actor = Actor(15, 3, SACConfig()).to(device)
    torch_device = torch.device(device if device != "cuda" else "cuda:0")

    def act(obs):
        with torch.no_grad():
            return actor.deterministic(torch.as_tensor(obs, device=torch_device)).cpu().numpy()

    return act


def memory_bytes(device: str):
    import warp as wp

    if not device.startswith("cuda"):
        return None
    try:
        return int(wp.get_mempool_used_mem_current(device))
    except Exception:   # older Warp without mempool statistics
        return None


def release_device_memory(device: str) -> None:
    """Free what earlier runs of this process left on a CUDA device (torch's cache, Warp's memory
    pool), so that the next run, or a worker process, finds the card's memory; nothing on a CPU."""
    gc.collect()
    if not device.startswith("cuda"):
        return
    import torch
    import warp as wp

    wp.synchronize_device(device)
    torch.cuda.empty_cache()
    kept = wp.get_mempool_release_threshold(device)
    wp.set_mempool_release_threshold(device, 0)       # releases the pool's free blocks at the next sync
    wp.synchronize_device(device)
    wp.set_mempool_release_threshold(device, kept)


def mission_kwargs(args) -> dict:
    """Mission keywords of the options: the forward model's backend, the plume's overlap and SOR
    solver, and the plume's grid if given."""
    from gsl_mujoco.config import ConfigError, PlumeConfig

    kw = {"autonomy_overrides": {"forward.backend": args.forward_backend},
          "overlap_plume": {"auto": None, "on": True, "off": False}[args.overlap_plume],
          "sor_solver": args.sor_solver}
    if args.plume_grid:
        if len(args.plume_grid) != 3:
            raise ConfigError(f"--plume-grid {args.plume_grid}: give three cell counts NX,NY,NZ (e.g. 16,8,8)")
        kw["plume_cfg"] = PlumeConfig(grid=tuple(args.plume_grid))
    return kw


def compare_missions(stage: str, n: int, **kw) -> tuple:
    """(n single-world Missions, one Mission of n worlds) on the same worlds: single i is world i of
    the batched one (child i of its SeedSequence); kw are Mission's keywords for all of them."""
    from gsl_mujoco.mission import Mission

    children = np.random.SeedSequence(0).spawn(n)
    return [Mission(stage, nplume=1, seeds=[children[i]], **kw) for i in range(n)], Mission(stage, nplume=n, seed=0, **kw)


def separate_vs_batched(args, n: int) -> dict:
    """n single-world Missions stepped one after another vs one Mission of n worlds, on the same worlds:
    single i replays world i of the batched mission (child i of its SeedSequence) under the same random
    actions, so both do the same work (scenes, phases, estimator updates). Neither runs the block timer
    (its device syncs would slow the batched one); with --hotspots both run under cProfile and the
    result lists each one's hotspots (calls per step of the n worlds: what grows with the batch)."""
    singles, batched = compare_missions(f"stage{args.stage}", n, vehicle=args.vehicle, device=args.device,
                                        **mission_kwargs(args))

    def separate_step(actions):
        return [m.step(actions[i:i + 1])[4]["phase"] for i, m in enumerate(singles)]

    rates, tracking, profiles = {}, {}, {}
    for name, step, start in (("separate", separate_step, lambda: [m.reset() for m in singles]),
                              ("batched", lambda a: batched.step(a)[4]["phase"], batched.reset)):
        start()
        rng = np.random.default_rng(0)
        for _ in range(args.warmup):
            step(rng.uniform(-1, 1, (n, 3)))
        phase1 = 0
        profile = cProfile.Profile() if args.hotspots else None
        t0 = time.perf_counter()
        if profile is not None:
            profile.enable()
        for _ in range(args.steps):
            phase1 += int(np.sum(np.asarray(step(rng.uniform(-1, 1, (n, 3)))).reshape(-1) == 1))
        if profile is not None:
            profile.disable()
            profiles[name] = hotspots(profile, args.steps, args.hotspots)
        rates[name] = args.steps * n / (time.perf_counter() - t0)
        tracking[name] = phase1 / (args.steps * n)
    out = {"worlds": n, "separate_agent_steps_per_s": rates["separate"], "batched_agent_steps_per_s": rates["batched"],
           "speedup": rates["batched"] / rates["separate"], "target_speedup": 8, "phase1_fraction": tracking}
    if profiles:
        out["hotspots"] = profiles
    return out


def overlap_comparison(args, n: int, dpp: int, rounds: int = 2) -> dict:
    """Unprofiled closed loop (policy included) of n plume worlds with Mission.overlap_plume off and
    on, the two missions stepped in alternate rounds of args.steps (the machine's drift hits both);
    without --sor-chunk-worlds each takes the Mission's default chunk (on a GPU 0 and 32)."""
    from gsl_mujoco.mission import Mission

    kw = mission_kwargs(args)
    missions = {name: Mission(f"stage{args.stage}", nplume=n, drones_per_plume=dpp, vehicle=args.vehicle,
                              device=args.device, seed=0, **{**kw, "overlap_plume": on})
                for name, on in (("off", False), ("on", True))}
    act = policy_forward("cuda" if args.device.startswith("cuda") else "cpu", n * dpp)
    obs = {}
    for name, m in missions.items():
        obs[name] = m.reset()
        rng = np.random.default_rng(0)
        for _ in range(args.warmup):
            obs[name] = m.step(rng.uniform(-1, 1, (m.nworld, 3)))[0]
    rates, tracking = {name: [] for name in missions}, {name: 0 for name in missions}
    for _ in range(rounds):
        for name, m in missions.items():
            t0 = time.perf_counter()
            for _ in range(args.steps):
                obs[name], _, _, _, info = m.step(act(obs[name]))
                tracking[name] += int((info["phase"] == 1).sum())
            rates[name].append(args.steps * m.nworld / (time.perf_counter() - t0))
    return {"plume_worlds": n, "drones_per_plume": dpp, "off_agent_steps_per_s": rates["off"],
            "on_agent_steps_per_s": rates["on"], "speedup": float(np.median(rates["on"]) / np.median(rates["off"])),
            "phase1_fraction": {name: k / (rounds * args.steps * n * dpp) for name, k in tracking.items()}}


def workers_comparison(args, counts: list, plumes: int, dpp: int) -> list:
    """Closed-loop agent steps/s of GSLVectorEnv with its plume worlds split over 1, 2, ...
    processes (on CUDA each process drives the card with its own context; the autonomy runs on its
    host core), the policy's forward pass in the parent as in training."""
    from gsl_mujoco.envs.vector import GSLVectorEnv

    out = []
    for workers in counts:
        env = GSLVectorEnv(f"stage{args.stage}", num_plumes=plumes, drones_per_plume=dpp, vehicle=args.vehicle,
                           device=args.device, seed=0, workers=workers, **mission_kwargs(args))
        act = policy_forward("cuda" if args.device.startswith("cuda") else "cpu", env.num_envs)
        obs = env.reset(seed=0)[0]
        rng = np.random.default_rng(0)
        for _ in range(args.warmup):
            obs = env.step(rng.uniform(-1, 1, (env.num_envs, 3)))[0]
        tracking = 0
        t0 = time.perf_counter()
        for _ in range(args.steps):
            obs, _, _, _, info = env.step(act(obs))
            tracking += int(np.sum(info["learn_mask"]))
        out.append({"workers": workers, "plume_worlds": plumes, "drones_per_plume": dpp,
                    "agent_steps_per_s": args.steps * env.num_envs / (time.perf_counter() - t0),
                    "phase1_fraction": tracking / (args.steps * env.num_envs)})
        env.close()
        del env, obs, info, act
        release_device_memory(args.device)
    return out


def run(args) -> dict:
    from gsl_mujoco.config import PlumeConfig
    from gsl_mujoco.config._validate import check_int
    from gsl_mujoco.mission import Mission
    from gsl_mujoco.warp_util import resolve_device

    from ._common import run_mission

    check_int("hotspots", args.hotspots, 0)
    check_int("overlap_compare", args.overlap_compare, 0)
    save_partial = getattr(args, "save_partial", lambda partial: None)    # set by `gsl bench`
    device = resolve_device(args.device)
    kw = mission_kwargs(args)
    out = {"device": device, "stage": args.stage, "vehicle": args.vehicle,
           "forward_backend": args.forward_backend, "overlap_plume": args.overlap_plume,
           "sor_solver": kw["sor_solver"], "runs": [],
           "plume_grid": list(kw.get("plume_cfg", PlumeConfig()).grid)}
    for dpp in args.drones_per_plume:
        for n in args.nworld:
            release_device_memory(device)     # the previous run's arrays, before counting this one's
            before = memory_bytes(device)
            m = Mission(f"stage{args.stage}", nplume=n, drones_per_plume=dpp, vehicle=args.vehicle,
                        device=device, seed=0, profile=True, **kw)
            used = memory_bytes(device)
            res = run_mission(m, args.steps, args.warmup, policy_forward("cuda" if device.startswith("cuda")
                                                                         else "cpu", m.nworld), top=args.hotspots)
            res.update(plume_worlds=n, drones_per_plume=dpp)
            if used is not None and before is not None:
                res["device_bytes_per_plume_world"] = (used - before) / n
            out["runs"].append(res)
            save_partial(out)
            del m
    if args.overlap_compare:
        out["overlap"] = []
        for dpp in args.drones_per_plume:
            out["overlap"].append(overlap_comparison(args, args.overlap_compare, dpp))
            save_partial(out)
    if args.compare:
        out["batched_vs_separate"] = separate_vs_batched(args, args.compare)
        save_partial(out)
    if args.workers:
        release_device_memory(device)
        plumes = max(args.nworld)
        out["workers"] = [row for dpp in args.drones_per_plume
                          for row in workers_comparison(args, args.workers, plumes, dpp)]
    return out
