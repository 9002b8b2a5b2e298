"""Host <-> device copies per step of the closed loop with the estimators on the device, counted by
call site: ``python bench/transfers.py [--nworld 16] [--steps 40]`` prints JSON.

Issue 5 asks for no per-step host copies beyond the policy's observation and action. This counts
what is left: every Warp upload (an array made from host data) and download (``.numpy()``), and
every torch upload (``torch.as_tensor`` of a numpy array) and download (``.numpy()``, ``.item()``,
``.tolist()``), attributed to the innermost gsl_mujoco frame that asked for it. It runs on the CPU
(the same code path as on a GPU, where each of these is a copy and most a stream sync), with the
small estimator arrays of bench/host_cost.py.
"""
import argparse
import collections
import json
import traceback

import numpy as np
import torch
import warp as wp

from gsl_mujoco.benchmarks.rollout import policy_forward
from gsl_mujoco.config import PlumeConfig
from gsl_mujoco.mission import Mission
from host_cost import SMALL           # bench/host_cost.py, beside this script


def call_site() -> str:
    frames = [f for f in traceback.extract_stack()[:-2] if "/gsl_mujoco/" in f.filename]
    return f"{frames[-1].filename.split('gsl_mujoco/')[-1]}:{frames[-1].lineno}" if frames else "?"


def count_transfers(counts: collections.Counter) -> None:
    """Wrap the copy entry points so that each call adds one to counts[(kind, call site)]."""
    def wrap(owner, name, kind, only=None):
        original = getattr(owner, name)

        def counted(*args, **kwargs):
            if only is None or only(*args):
                counts[(kind, call_site())] += 1
            return original(*args, **kwargs)
        setattr(owner, name, counted)

    wrap(wp.array, "numpy", "warp download")
    wrap(wp.array, "_init_from_data", "warp upload")
    for name in ("numpy", "item", "tolist"):
        wrap(torch.Tensor, name, "torch download")
    wrap(torch, "as_tensor", "torch upload", only=lambda x, *rest: isinstance(x, np.ndarray))


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--nworld", type=int, default=16)
    parser.add_argument("--steps", type=int, default=40)
    parser.add_argument("--warmup", type=int, default=200)
    args = parser.parse_args()
    mission = Mission("stage1", nplume=args.nworld, seed=0, plume_cfg=PlumeConfig(grid=(16, 8, 8)),
                      autonomy_overrides={"forward.backend": "warp", **SMALL})
    act = policy_forward("cpu", mission.nworld)
    obs = mission.reset()
    for _ in range(args.warmup):
        obs = mission.step(act(obs))[0]
    counts = collections.Counter()
    count_transfers(counts)
    tracking = 0
    for _ in range(args.steps):
        obs, _, _, _, info = mission.step(act(obs))
        tracking += int((info["phase"] == 1).sum())
    per_step = {f"{kind} {site}": n / args.steps for (kind, site), n in counts.most_common()}
    kinds = collections.Counter()
    for (kind, _), n in counts.items():
        kinds[kind] += n / args.steps
    print(json.dumps({"nworld": args.nworld, "steps": args.steps, "phase1_fraction": tracking / (args.steps * args.nworld),
                      "per_step_total": sum(kinds.values()), "per_step_by_kind": dict(kinds),
                      "per_step_by_site": per_step}, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
