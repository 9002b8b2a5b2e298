"""``gsl tune-alpha``: choose the Grünwald-Letnikov order alpha of Eq. (gl_weights) by grid search
over deterministic survey trajectories (paper III-A-1), scored by the MLE localisation error.

Each trajectory is one world of a PlumeWorld: a source in the Stage 1 region, a random wind direction,
a spin-up so the plume fills the downwind region, then a lawnmower of crosswind legs closing in from
60 m to 6 m downwind at the height of the buoyant plume axis. The flights are simulated once and
recorded (positions, readings, local winds); every alpha then replays the same record through the
MLE, fed as Algorithm 1 feeds it (detections until the estimate is valid, then every sample).
"""
from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

import numpy as np

NAME = "tune-alpha"
HELP = "grid-search the fractional wind filter order alpha on survey flights in the plume world"

# Survey geometry (ours): crosswind legs of +-LEG_HALF m at these downwind distances, flown at SPEED.
LEGS = (60.0, 45.0, 30.0, 20.0, 12.0, 6.0)   # [m] downwind of the source
LEG_HALF = 30.0                               # [m]
SPEED = 4.0                                   # [m/s], half of v_max
STAGE1_REGION = ((88.0, 168.0), (44.0, 84.0), (0.0, 12.0))   # central 80 x 40 m (paper V-A), z (sim)


def parse_grid(text: str) -> np.ndarray:
    """'start:stop:step' (inclusive) or comma-separated values -> sorted alphas."""
    from ..config import ConfigError

    try:
        if ":" in text:
            start, stop, step = (float(v) for v in text.split(":"))
            n = int(round((stop - start) / step))
            values = start + step * np.arange(n + 1)
        else:
            values = np.array([float(v) for v in text.split(",")])
    except ValueError:
        raise ConfigError(f"--grid = {text!r} must be 'start:stop:step' or 'a,b,c'") from None
    values = np.round(values, 10)
    if values.size == 0 or np.any(values < -0.9 - 1e-12) or np.any(values > 1e-12):
        raise ConfigError(f"--grid = {text!r} gives {values.tolist()}; alpha must lie in [-0.9, 0]")
    return np.unique(np.clip(values, -0.9, 0.0))


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--grid", default="-0.9:0:0.1", help="alphas: 'start:stop:step' or 'a,b,c'")
    parser.add_argument("--trajectories", type=int, default=16, help="survey flights (worlds)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", type=Path, default=None,
                        help="result JSON (default: gsl_mujoco/estimation/alpha.json)")
    parser.add_argument("--device", default=None, help="Warp device for the plume world (default: cuda if any)")
    parser.add_argument("--spinup", type=float, default=60.0, help="plume spin-up before the survey [s]")
    parser.add_argument("--eval-every", type=int, default=10, help="MLE estimate every this many steps")
    parser.add_argument("--max-steps", type=int, default=None, help="cut the survey short (smoke tests)")
    parser.add_argument("--save-record", type=Path, default=None,
                        help="also store the recorded flights (positions, readings, winds, sources) as .npz")
    parser.add_argument("--record", type=Path, default=None,
                        help="replay flights stored by --save-record instead of simulating them")


def survey_path(source: np.ndarray, direction: float, plume_cfg) -> np.ndarray:
    """Waypoints (M,3) of the lawnmower for one world, in the domain and the flight band."""
    ex = np.array([math.cos(direction), math.sin(direction), 0.0])
    ey = np.array([-ex[1], ex[0], 0.0])
    speed = plume_cfg.mean_wind_speed
    pts = []
    for j, s in enumerate(LEGS):
        age = s / speed
        rise = plume_cfg.buoyancy / plume_cfg.buoyancy_decay * (1.0 - math.exp(-plume_cfg.buoyancy_decay * age))
        z = source[2] + rise
        for c in ((-LEG_HALF, LEG_HALF) if j % 2 == 0 else (LEG_HALF, -LEG_HALF)):
            p = source + s * ex + c * ey
            p[2] = z
            pts.append(p)
    lo = np.array([1.0, 1.0, 4.0])                                   # flight band z in [4, 60] (paper V-A)
    hi = np.array([plume_cfg.domain[0] - 1.0, plume_cfg.domain[1] - 1.0, 60.0])
    return np.clip(np.array(pts), lo, hi)


def sample_path(waypoints: np.ndarray, step: float, n: int) -> np.ndarray:
    """n positions (n,3) spaced `step` m apart along the polyline (held at its end)."""
    seg = np.linalg.norm(np.diff(waypoints, axis=0), axis=1)
    cum = np.concatenate(([0.0], np.cumsum(seg)))
    s = np.minimum(np.arange(n) * step, cum[-1])
    return np.stack([np.interp(s, cum, waypoints[:, i]) for i in range(3)], axis=1)


def record(args, plume_cfg, sensor_cfg):
    """Fly all surveys in one batched PlumeWorld -> dict of (W,T,...) arrays and the sources."""
    from tqdm import tqdm

    from ..plume.world import PlumeWorld
    from ..sensing import Sensor
    from ..warp_util import init_warp

    import warp as wp

    init_warp()
    device = args.device or ("cuda" if wp.is_cuda_available() else "cpu")
    W = args.trajectories
    rng = np.random.default_rng(args.seed)
    region = np.array(STAGE1_REGION)
    sources = rng.uniform(region[:, 0], region[:, 1], size=(W, 3))
    world = PlumeWorld(plume_cfg, W, device)
    seeds = args.seed * 1000 + np.arange(W)
    world.reset(seeds, sources, np.zeros((W, 0, 4)), np.zeros(W, np.int64),
                direction=rng.uniform(0.0, 2.0 * math.pi, size=W))
    mean = world.wind.mean_wind()
    direction = np.arctan2(mean[:, 1], mean[:, 0])                  # where the mean wind blows to
    paths = [survey_path(sources[w], direction[w], plume_cfg) for w in range(W)]
    length = max(float(np.sum(np.linalg.norm(np.diff(p, axis=0), axis=1))) for p in paths)
    dt = plume_cfg.control_dt
    steps = int(math.ceil(length / (SPEED * dt))) + 1
    if args.max_steps is not None:
        steps = min(steps, args.max_steps)
    pos = np.stack([sample_path(p, SPEED * dt, steps) for p in paths])  # (W,T,3)
    sensor = Sensor(sensor_cfg, W, seed=args.seed)
    spin = int(round(args.spinup / dt))
    y = np.zeros((W, steps))
    wind = np.zeros((W, steps, 3))
    for _ in tqdm(range(spin), desc="spin-up", file=sys.stderr):
        world.step()
    for k in tqdm(range(steps), desc="survey", file=sys.stderr):
        r = pos[:, k:k + 1, :]
        y[:, k] = sensor.measure(world.concentration(r)[:, 0])
        wind[:, k] = world.wind_at(r)[:, 0]
        world.step()
    return {"r": pos, "y": y, "wind": wind, "source": sources, "direction": direction,
            "device": device, "steps": steps}


def replay(alpha: float, rec: dict, plume_cfg, sensor_cfg, eval_every: int) -> np.ndarray:
    """Localisation errors (W, checkpoints) of the MLE with this alpha; NaN where not yet valid."""
    from ..config import MLEConfig
    from ..estimation.mle import MLE
    from ..sensing import detected, signal

    W, T = rec["y"].shape
    mle = MLE(MLEConfig(alpha=float(alpha)), plume_cfg, W, sensor_cfg=sensor_cfg)
    tracking = np.zeros(W, dtype=bool)
    errors = []
    for k in range(T):
        y = rec["y"][:, k]
        det = detected(signal(y, sensor_cfg), sensor_cfg)
        mle.add(y, rec["r"][:, k], rec["wind"][:, k], mask=det | tracking)
        if (k + 1) % eval_every == 0 or k == T - 1:
            theta, valid = mle.estimate()
            tracking |= valid
            errors.append(np.where(valid, np.linalg.norm(theta - rec["source"], axis=1), np.nan))
    return np.stack(errors, axis=1)


def run(args) -> int:
    from tqdm import tqdm

    from ..config import ALPHA_FILE, MLEConfig, PlumeConfig, SensorConfig

    grid = parse_grid(args.grid)
    plume_cfg, sensor_cfg = PlumeConfig(), SensorConfig()
    if args.record is not None:
        with np.load(args.record) as f:
            rec = {k: f[k] for k in f.files}
        rec.update(steps=rec["y"].shape[1], device=f"replay of {args.record.name}")
    else:
        rec = record(args, plume_cfg, sensor_cfg)
    if args.save_record is not None:
        np.savez_compressed(args.save_record, **{k: rec[k] for k in ("r", "y", "wind", "source", "direction")})
    mean_err, median_err, valid_frac = [], [], []
    for alpha in tqdm(grid, desc="alpha", file=sys.stderr):
        err = replay(alpha, rec, plume_cfg, sensor_cfg, args.eval_every)
        seen = np.isfinite(err).any()
        mean_err.append(float(np.nanmean(err)) if seen else None)       # None: never a valid estimate
        median_err.append(float(np.nanmedian(err)) if seen else None)
        valid_frac.append(float(np.isfinite(err).mean()))
    if all(e is None for e in mean_err):
        print("no survey produced a valid MLE estimate; nothing written", file=sys.stderr)
        return 1
    best = int(np.argmin([np.inf if e is None else e for e in mean_err]))
    base = MLEConfig(alpha=0.0)
    result = {
        "alpha": float(grid[best]),
        "grid": [float(a) for a in grid],
        "errors": mean_err,
        "median_errors": median_err,
        "valid_fraction": valid_frac,
        "settings": {
            "score": "mean MLE localisation error [m] over checkpoints where the estimate is valid",
            "trajectories": int(rec["y"].shape[0]), "seed": args.seed, "spinup_s": args.spinup,
            "eval_every": args.eval_every, "steps": rec["steps"], "device": rec["device"],
            "legs_downwind_m": list(LEGS), "leg_half_width_m": LEG_HALF, "speed_m_s": SPEED,
            "source_region": [list(b) for b in STAGE1_REGION], "window": base.window,
            "wind_history": base.wind_history, "eps_mle": base.eps_mle, "coarse": list(base.coarse),
            "refine_levels": base.refine_levels, "detections_in_record": int(
                (rec["y"] - sensor_cfg.bias > sensor_cfg.detection_threshold).sum()),
        },
    }
    out = args.out or ALPHA_FILE
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(result, indent=2) + "\n")
    print(json.dumps({k: result[k] for k in ("alpha", "grid", "errors")}))
    print(f"wrote {out}", file=sys.stderr)
    return 0
