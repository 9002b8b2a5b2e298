"""Torch operations per step in each block of the closed loop, warp path: ``python bench/torch_ops.py
[--worlds 16] [--device cpu]`` prints JSON (a progress bar on stderr).

The paper's setting with ``forward.backend = "warp"`` (the estimators' path on a card), counted on the
device given (here the CPU: the same operations as on a card, where most are a kernel launch and
~5-15 us of the host's time). Only operations called from outside torch count (an operation's own
sub-operations do not); Warp's launches are not torch operations and do not count.
"""
import argparse
import json
from collections import Counter

import numpy as np
from torch.profiler import ProfilerActivity, profile

from tqdm import tqdm

from gsl_mujoco.mission import Mission
from small_batch_trace import check_counts, mark_blocks


def block_of(event) -> str:
    parent = event.cpu_parent
    while parent is not None:
        if parent.name.startswith("block:"):
            return parent.name[6:]
        parent = parent.cpu_parent
    return "outside blocks"


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--worlds", type=int, default=16)
    parser.add_argument("--device", default="cpu")
    parser.add_argument("--steps", type=int, default=20)
    parser.add_argument("--warmup", type=int, default=200)
    args = parser.parse_args()
    check_counts(parser, args, worlds=1, steps=1, warmup=0)
    mission = Mission("stage1", nplume=args.worlds, seed=0, device=args.device,
                      autonomy_overrides={"forward.backend": "warp"})
    mark_blocks(mission)
    mission.reset()
    rng = np.random.default_rng(0)
    for _ in tqdm(range(args.warmup), desc="warm-up", unit="step"):
        mission.step(rng.uniform(-1, 1, (args.worlds, 3)))
    tracking = 0
    with profile(activities=[ProfilerActivity.CPU]) as prof:
        for _ in range(args.steps):
            tracking += int((mission.step(rng.uniform(-1, 1, (args.worlds, 3)))[4]["phase"] == 1).sum())
    counts = Counter(block_of(e) for e in prof.events()
                     if e.name.startswith("aten::") and not (e.cpu_parent and e.cpu_parent.name.startswith("aten::")))
    print(json.dumps({"worlds": args.worlds, "device": args.device, "steps": args.steps,
                      "phase1_fraction": tracking / (args.steps * args.worlds),
                      "torch_ops_per_step": {k: v / args.steps for k, v in sorted(counts.items())},
                      "total_per_step": sum(counts.values()) / args.steps}, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
