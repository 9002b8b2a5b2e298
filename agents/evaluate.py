"""Evaluation of a method over many episodes: the rows of the paper's Table I and Table II.

Episodes run in batches of worlds (``Mission(autoreset=False)``, one drone per plume world, the
paper's setting). Per episode we keep the outcome, the final distance, the steps, the RCBF
statistics and the distance-vs-tracking-step trace that Figs. 3 and 4 need.

Conventions (paper V-B): "steps" are Phase 1 (tracking) steps, as in Table I, where the PF+KL
baseline's median of 2000 is the tracking horizon T_max; the RCBF statistics of Table II are over
Phase 1 steps (the paper reports them "across all episodes where plume was detected"). A violation
is a step that ends with the drone inside an obstacle (h(r) < 0) or outside the flight band.
"""
from __future__ import annotations

import math
import time

import numpy as np

from gsl_mujoco.config import ConfigError
from gsl_mujoco.config._validate import check_int
from gsl_mujoco.mission import Mission

from .policies import ONBOARD_METHOD, make_policy, policy_constants, policy_path


def run_episodes(method: str, stage: str = "stage1", episodes: int = 20, seed: int = 0,
                 vehicle: str = "kinematic", batch: int = 16, policy_file=None, device: str = "cpu",
                 progress: bool = True, mission_kwargs: dict | None = None, policy=None,
                 drones_per_plume: int = 1, action: str = "sample", workers: int = 1,
                 episode_ids=None) -> list:
    """Fly `episodes` episodes; one record (dict) per episode, in episode order. `policy` (states
    (W,15) -> actions (W,3)) overrides the method's own, e.g. an agent in training; `action`
    ('sample' or 'mean') is how a SAC policy acts (see policies.py), seeded per batch.
    drones_per_plume > 1 lets that many episodes share one plume world (source, obstacles, gas;
    each drone its own spawn): cheaper, less varied, for evaluations during training; `episodes`
    and `batch` must then be multiples of it. workers > 1 flies that many batches at once in
    worker processes (the records do not depend on it). `episode_ids` (one drone per plume world
    only) flies just those episodes of the evaluation with these episodes, seed and batch: the same
    scenes, spawns and noise streams, so a baseline replays its records; a SAC policy acting by
    sampling draws one stream per batch, so its replayed episodes are fresh samples. A SAC method's
    policy file flies with the onboard constants it was trained with (flight_overrides), under
    mission_kwargs' ``autonomy_overrides``, which win."""
    from tqdm import tqdm

    check_int("drones_per_plume", drones_per_plume, 1)
    check_int("workers", workers, 1)
    for name, value in (("episodes", episodes), ("batch", batch)):
        if value % drones_per_plume:
            raise ConfigError(f"{name} = {value!r} must be a multiple of drones_per_plume = {drones_per_plume}")
    if policy is not None and workers > 1:
        raise ConfigError(f"workers = {workers}: a policy function cannot be sent to worker processes; use 1")
    mission_kwargs = dict(mission_kwargs or {})
    if policy is None:
        make_policy(method, stage, policy_file, seed=seed, action=action)      # fail early on bad input
        mission_kwargs["autonomy_overrides"] = flight_overrides(method, stage, policy_file,
                                                                mission_kwargs.get("autonomy_overrides"))
    specs = [dict(method=method, stage=stage, first=first, n=min(batch, episodes - first),
                  seed=seed * 100_003 + first, dpp=drones_per_plume, vehicle=vehicle, device=device,
                  mission_kwargs=mission_kwargs, policy_file=policy_file, action=action)
             for first in range(0, episodes, batch)]
    if episode_ids is not None:
        specs = [_replay_spec(specs, list(episode_ids), episodes, batch, drones_per_plume)]
        episodes = specs[0]["n"]
    bar = tqdm(total=episodes, unit="episode", desc=f"{method} {stage}", disable=not progress)
    if workers == 1:
        records = [r for spec in specs for r in _fly_batch(spec, policy, bar)]
    else:
        import multiprocessing as mp
        from concurrent.futures import ProcessPoolExecutor

        from gsl_mujoco.envs.workers import ONE_THREAD, child_environment

        with child_environment(ONE_THREAD), ProcessPoolExecutor(max_workers=workers,
                                                                mp_context=mp.get_context("spawn")) as pool:
            futures = [pool.submit(_fly_batch, spec) for spec in specs]
            records = []
            for future in futures:
                records.extend(future.result())
                bar.update(len(records) - bar.n)
    bar.close()
    return records


def flight_overrides(method: str, stage: str, policy_file=None, overrides: dict | None = None) -> dict:
    """The onboard constants a method flies with: for a SAC policy those it was trained with
    (policies.policy_constants), then the `overrides` of ``--set`` on top; for the others `overrides`."""
    carried = policy_constants(policy_path(stage, policy_file)) if method == "sac" else {}
    return {**carried, **(overrides or {})}


def provenance(method: str, stage: str, policy_file=None, overrides: dict | None = None) -> dict:
    """What an evaluation ran with, for its JSON: every onboard constant (the default AutonomyConfig
    with the policy's own constants and the `overrides` of ``--set``, see flight_overrides; the mission
    sets only the flight band and v_max from the stage), the overrides themselves and, for a SAC
    policy, the constants it carries, the file and the SHA-256 of its bytes."""
    import dataclasses
    import hashlib

    from gsl_mujoco.autonomy import AutonomyConfig
    from gsl_mujoco.config.overrides import apply_overrides

    flown = flight_overrides(method, stage, policy_file, overrides)
    out = {"autonomy_config": dataclasses.asdict(apply_overrides(AutonomyConfig(), flown)),
           "overrides": dict(overrides or {})}
    if method == "sac":
        path = policy_path(stage, policy_file)
        out["policy_constants"] = policy_constants(path)
        out["policy_file"] = str(path)
        out["policy_sha256"] = hashlib.sha256(path.read_bytes()).hexdigest()
    return out


def _replay_spec(specs: list, ids: list, episodes: int, batch: int, dpp: int) -> dict:
    """One batch holding the episodes `ids` of the batches `specs`: world p of a batch seeded s is
    child p of SeedSequence(s) (Mission.reseed)."""
    if dpp != 1:
        raise ConfigError(f"episode_ids needs drones_per_plume = 1, not {dpp}")
    bad = [i for i in ids if not (isinstance(i, (int, np.integer)) and 0 <= i < episodes)]
    if bad or not ids:
        raise ConfigError(f"episode_ids = {ids!r} must be a non-empty list of episodes in [0, {episodes})")
    labels = [(i, specs[i // batch]["seed"], i % batch) for i in ids]
    seeds = [np.random.SeedSequence(s).spawn(w + 1)[w] for _, s, w in labels]
    replay = dict(specs[ids[0] // batch], n=len(ids), labels=labels)
    replay["mission_kwargs"] = {**replay["mission_kwargs"], "seeds": seeds}
    return replay


def _fly_batch(spec: dict, policy=None, bar=None) -> list:
    """One batch of episodes in one Mission (a worker process's unit of work)."""
    policy = policy or make_policy(spec["method"], spec["stage"], spec["policy_file"], seed=spec["seed"],
                                   action=spec["action"])
    mission = Mission(spec["stage"], nplume=spec["n"] // spec["dpp"], drones_per_plume=spec["dpp"],
                      method=ONBOARD_METHOD[spec["method"]], vehicle=spec["vehicle"], device=spec["device"],
                      seed=spec["seed"], autoreset=False, **spec["mission_kwargs"])
    labels = spec.get("labels") or [(spec["first"] + i, spec["seed"], i) for i in range(spec["n"])]
    return _fly(mission, policy, labels, bar)


def _fly(mission: Mission, policy, labels: list, bar) -> list:
    """Fly every drone's episode to its end; one record per drone, labelled (episode, batch seed, world)."""
    W = mission.nworld
    obs = mission.reset()
    trace = [[] for _ in range(W)]
    stats = {k: np.zeros(W) for k in ("active", "phase1", "violations")}
    max_corr = np.zeros(W)
    min_h = np.full(W, np.inf)
    final = np.full(W, np.nan)
    t0 = time.perf_counter()
    z_lo, z_hi = mission.task.flight_band
    while not mission.all_done:
        live = ~mission.done
        obs, _, term, trunc, info = mission.step(policy(obs))
        tracking = live & (info["phase"] == 1)
        for i in np.flatnonzero(tracking):
            trace[i].append(float(info["distance"][i]))
        stats["phase1"] += tracking
        stats["active"] += tracking & info["rcbf_active"]
        max_corr = np.where(tracking, np.maximum(max_corr, info["rcbf_correction"]), max_corr)
        min_h = np.where(tracking, np.minimum(min_h, info["clearance"]), min_h)
        r_z = mission.vehicle.position[:, 2]
        bad = (info["clearance"] < 0) | (r_z < z_lo - 1e-6) | (r_z > z_hi + 1e-6)
        stats["violations"] += live & bad
        ended = live & (term | trunc)
        final[ended] = info["distance"][ended]
        if bar is not None:
            bar.update(int(ended.sum()))
    wall = time.perf_counter() - t0
    out = []
    for i, (episode, batch_seed, world) in enumerate(labels):
        out.append({"episode": episode, "seed": batch_seed, "world": world,
                    "outcome": str(mission.outcome[i]), "final_distance": float(final[i]),
                    "steps": int(stats["phase1"][i]), "total_steps": int(mission.steps[i]),
                    "detected": bool(stats["phase1"][i] > 0),
                    "rcbf_active_steps": int(stats["active"][i]), "max_correction": float(max_corr[i]),
                    "min_barrier": float(min_h[i]), "violations": int(stats["violations"][i]),
                    "trace": trace[i], "wall_time_s": wall / W})
    return out


def summarize(records: list) -> dict:
    """The Table I and Table II figures of a list of episode records."""
    n = len(records)
    dist = np.array([r["final_distance"] for r in records])
    steps = np.array([r["steps"] for r in records])
    phase1 = sum(r["steps"] for r in records)
    finite_h = [r["min_barrier"] for r in records if math.isfinite(r["min_barrier"])]
    return {
        "episodes": n,
        "success_rate": float(np.mean([r["outcome"] == "success" for r in records])) if n else float("nan"),
        "collision_rate": float(np.mean([r["outcome"] == "collision" for r in records])) if n else float("nan"),
        "detection_rate": float(np.mean([r["detected"] for r in records])) if n else float("nan"),
        "median_final_distance": float(np.median(dist)),
        "p5_final_distance": float(np.percentile(dist, 5)),
        "p95_final_distance": float(np.percentile(dist, 95)),
        "median_steps": float(np.median(steps)),
        "median_total_steps": float(np.median([r["total_steps"] for r in records])),
        "rcbf_active_fraction": sum(r["rcbf_active_steps"] for r in records) / phase1 if phase1 else 0.0,
        "max_correction": max((r["max_correction"] for r in records), default=0.0),
        "min_barrier": min(finite_h) if finite_h else float("inf"),
        "violations": int(sum(r["violations"] for r in records)),
    }


def table_rows(label: str, s: dict) -> tuple:
    """Markdown rows of Table I and Table II for one method."""
    t1 = (f"| {label} | {100 * s['success_rate']:.1f}% | {s['median_final_distance']:.1f} "
          f"[{s['p5_final_distance']:.1f}, {s['p95_final_distance']:.1f}] m | {s['median_steps']:.0f} |")
    t2 = (f"| {label} | {100 * s['rcbf_active_fraction']:.1f}% | {s['max_correction']:.2f} | "
          f"{s['min_barrier']:.2f} m | {s['violations']} |")
    return t1, t2


TABLE1_HEADER = "| Method | Success | Med. Dist. [5th, 95th] | Med. Steps |\n|---|---|---|---|"
TABLE2_HEADER = "| Method | Active | Max Corr. | Min h(r) | Violations |\n|---|---|---|---|---|"
