"""What the host still spends per drone when the estimators' arithmetic is small, on a CPU:
``python bench/host_cost.py --nworld 1024 [--forward-backend warp] [--hotspots 40]`` prints JSON.

The closed loop of the paper's setting on a 16x8x8 plume with 20 particles per filter, an 8x4x2
coarse MLE grid, one refinement level and one hill-climb move, so that the kernels and array
arithmetic whose size the card absorbs (particles, hypotheses, samples) cost little and what is left
outside the plume is the host's per-step and per-drone work: with ``--hotspots`` the functions
that spend it (cProfile), Warp's kernel launches (``invoke``) and the plume's graph replay
(``capture_launch``) among them.
"""
import argparse
import json

from gsl_mujoco.benchmarks._common import run_mission
from gsl_mujoco.benchmarks.rollout import policy_forward
from gsl_mujoco.config import PlumeConfig
from gsl_mujoco.mission import Mission

SMALL = {"pf.particles": 20, "mle.coarse": (8, 4, 2), "mle.refine_levels": 1, "mle.polish_steps": 1}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--nworld", type=int, default=1024)
    parser.add_argument("--forward-backend", choices=("numpy", "warp"), default="warp")
    parser.add_argument("--steps", type=int, default=10)
    parser.add_argument("--warmup", type=int, default=200)
    parser.add_argument("--hotspots", type=int, default=0)
    args = parser.parse_args()
    mission = Mission("stage1", nplume=args.nworld, seed=0, profile=True, plume_cfg=PlumeConfig(grid=(16, 8, 8)),
                      autonomy_overrides={"forward.backend": args.forward_backend, **SMALL})
    result = run_mission(mission, args.steps, args.warmup, policy_forward("cpu", mission.nworld), top=args.hotspots)
    result.update(nworld=args.nworld, forward_backend=args.forward_backend, small_estimators=SMALL)
    print(json.dumps(result, indent=1, default=list))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
