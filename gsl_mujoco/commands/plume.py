"""``gsl plume``: simulate the plume world and draw the two panels of the paper's Fig. 2."""
from __future__ import annotations

import argparse
import math
from pathlib import Path

NAME = "plume"
HELP = "simulate wind + puffs around random obstacles and draw Fig. 2 (mean |u|, column concentration)"

SLICE_HEIGHT = 10.0          # height of the wind-speed slice [m] (paper Fig. 2a; the WMO 10 m level)
OBSTACLE_RADIUS = (5.0, 12.0)  # [m] (sim)
COLUMN_GAMMA = 0.5           # colour scale of panel (b): C^0.5 shows the plume's edges and core (ours)
SOURCE_CLEARANCE = 3.0       # obstacles stay this far beyond their radius from the source [m] (ours)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--seconds", type=float, default=30.0, help="simulated time [s]")
    parser.add_argument("--out", type=Path, default=Path("media/plume.png"), help="output PNG")
    parser.add_argument("--seed", type=int, default=0, help="episode seed (obstacles, gusts, puffs)")
    parser.add_argument("--device", default="cpu", help="Warp device: cpu or cuda")
    parser.add_argument("--obstacles", type=int, default=3, help="number of random spheres")
    parser.add_argument("--direction-deg", type=float, default=0.0,
                        help="mean wind direction (toward), counter-clockwise from +x [deg]")


def random_obstacles(rng, n: int, source, domain) -> list:
    """n non-overlapping spheres (cx, cy, cz, r) downwind of a source near x = 0.2 L_x, none
    within SOURCE_CLEARANCE of covering it, so the plume meets their wakes."""
    lx, ly, _ = domain
    found = []
    for _ in range(1000 * max(n, 1)):
        if len(found) == n:
            break
        r = rng.uniform(*OBSTACLE_RADIUS)
        c = (rng.uniform(source[0] + 15.0, min(source[0] + 130.0, lx - r)),
             rng.uniform(0.5 * ly - 30.0, 0.5 * ly + 30.0), rng.uniform(0.0, 10.0))
        if math.dist(c, source) <= r + SOURCE_CLEARANCE:
            continue
        if any(math.dist(c, o[:3]) <= r + o[3] for o in found):
            continue
        found.append((*c, r))
    if len(found) < n:
        raise ValueError(f"--obstacles {n}: could not place that many non-overlapping spheres")
    return found


def run(args) -> int:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np
    from matplotlib.colors import PowerNorm
    from matplotlib.patches import Circle
    from tqdm import tqdm

    from ..config import PlumeConfig
    from ..plume import PlumeWorld, column_density

    cfg = PlumeConfig(wind_direction_deg=args.direction_deg % 360.0)
    lx, ly, lz = cfg.domain
    source = (0.2 * lx, 0.5 * ly, 2.0)
    rng = np.random.default_rng(args.seed)
    obs = random_obstacles(rng, args.obstacles, source, cfg.domain)
    world = PlumeWorld(cfg, 1, device=args.device)
    obstacles = np.asarray(obs, float).reshape(1, -1, 4)
    world.reset([args.seed], [source], obstacles, [len(obs)])

    nx, ny, _ = cfg.grid
    dx, dy, _ = cfg.cell_size
    xc, yc = (np.arange(nx) + 0.5) * dx, (np.arange(ny) + 0.5) * dy
    slice_pts = np.stack([*np.meshgrid(xc, yc, indexing="ij"), np.full((nx, ny), SLICE_HEIGHT)], -1)
    slice_pts = slice_pts.reshape(1, -1, 3)
    speed = np.zeros(nx * ny)
    steps = max(1, int(round(args.seconds / cfg.control_dt)))
    for _ in tqdm(range(steps), desc="plume", unit="step"):
        world.step()
        speed += np.linalg.norm(world.wind_at(slice_pts)[0], axis=-1)
    speed = (speed / steps).reshape(nx, ny)

    res = 1.0
    gx, gy = np.arange(0.0, lx, res) + res / 2, np.arange(0.0, ly, res) + res / 2
    xy = np.stack(np.meshgrid(gx, gy, indexing="ij"), -1).reshape(-1, 2)
    snap = world.puffs.snapshot()
    column = column_density(xy, snap["pos"], snap["sigma"], snap["mass"], top=lz).reshape(len(gx), len(gy))

    fig, (ax_a, ax_b) = plt.subplots(1, 2, figsize=(13, 3.9), constrained_layout=True)
    im = ax_a.pcolormesh(np.arange(nx + 1) * dx, np.arange(ny + 1) * dy, speed.T, cmap="viridis",
                         shading="flat")
    fig.colorbar(im, ax=ax_a, label="mean |u| [m/s]")
    ax_a.set_title(f"(a) mean wind speed at z = {SLICE_HEIGHT:g} m (max {speed.max():.2f} m/s)")
    im = ax_b.pcolormesh(np.arange(len(gx) + 1) * res, np.arange(len(gy) + 1) * res, column.T,
                         cmap="inferno", shading="flat", norm=PowerNorm(COLUMN_GAMMA, vmin=0.0))
    fig.colorbar(im, ax=ax_b, label="column-integrated C [kg/m$^2$]")
    ax_b.set_title(f"(b) column-integrated concentration at t = {world.time:g} s")
    ax_b.plot(*world.source[0, :2], marker="*", color="cyan", markersize=14, markeredgecolor="k",
              linestyle="none", label="source")
    ax_b.legend(loc="upper right", fontsize=8)
    for ax in (ax_a, ax_b):
        for cx, cy, cz, r in obs:
            ax.add_patch(Circle((cx, cy), r, fill=False, color="w", lw=1.0, ls="--"))
            if abs(SLICE_HEIGHT - cz) < r:
                rs = math.sqrt(r * r - (SLICE_HEIGHT - cz) ** 2)
                ax.add_patch(Circle((cx, cy), rs, fill=False, color="w", lw=1.5))
        ax.set_xlim(0, lx)
        ax.set_ylim(0, ly)
        ax.set_aspect("equal")
        ax.set_xlabel("x [m]")
        ax.set_ylabel("y [m]")
    args.out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(args.out, dpi=130)
    print(f"wrote {args.out}: {world.puffs.released} puffs released, "
          f"mean wind {np.round(world.wind.mean_wind()[0], 2).tolist()} m/s")
    return 0
