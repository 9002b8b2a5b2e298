"""Where the time of a small batch goes on a card: ``python bench/small_batch_trace.py --device cuda
--worlds 16 [--steps 20] [--top 40]`` prints JSON.

The worlds of ``gsl bench rollout --compare`` (16 single-world Missions stepped one after another,
and one Mission of 16 worlds on the same worlds and actions), each stepped under torch.profiler:
per step of the 16 worlds, the host's time in each operation (CUDA runtime and driver calls,
synchronisations among them), the card's time in each kernel, and how busy the card was. It tells
whether a small batch waits for the host's launches or for the card's chain of kernels.
"""
import argparse
import json
import time

import numpy as np
import torch
from torch.autograd import DeviceType
from torch.profiler import ProfilerActivity, profile

from tqdm import tqdm

from gsl_mujoco.benchmarks.rollout import compare_missions
from gsl_mujoco.timing import BlockTimer


class MarkedTimer(BlockTimer):
    """The Mission's block timer without device syncs, each block also a torch.profiler range."""

    def __call__(self, name: str):
        return _marked(super().__call__(name), name)


class _marked:
    def __init__(self, block, name):
        self.block, self.range = block, torch.profiler.record_function(f"block:{name}")

    def __enter__(self):
        self.range.__enter__()
        return self.block.__enter__()

    def __exit__(self, *exc):
        self.block.__exit__(*exc)
        return self.range.__exit__(*exc)


def mark_blocks(mission) -> None:
    """Mark the blocks of the timer that the Mission shares with its onboard autonomy as profiler
    ranges ("block:<name>"), without the device syncs of its profiled mode."""
    mission.timer.__class__, mission.timer.enabled, mission.timer.sync = MarkedTimer, True, None


def check_counts(parser, args, **least) -> None:
    """parser.error naming the option whose count is below its least value (least: option -> minimum)."""
    for name, low in least.items():
        if getattr(args, name) < low:
            parser.error(f"--{name} {getattr(args, name)}: give at least {low}")


def _missions(worlds: int, device: str) -> dict:
    singles, batched = compare_missions("stage1", worlds, device=device, autonomy_overrides={"forward.backend": "warp"})
    for m in singles + [batched]:
        mark_blocks(m)
    return {"separate": (lambda a: [m.step(a[i:i + 1]) for i, m in enumerate(singles)],
                         lambda: [m.reset() for m in singles]),
            "batched": (batched.step, batched.reset)}


def _summary(prof, steps: int, top: int, cuda: bool) -> dict:
    events = prof.key_averages()
    host = sorted((e for e in events if not e.key.startswith("block:")), key=lambda e: -e.self_cpu_time_total)[:top]
    out = {"host_ms_per_step": [{"name": e.key, "calls_per_step": e.count / steps,
                                 "self_ms_per_step": e.self_cpu_time_total / 1e3 / steps} for e in host]}
    if cuda:       # the card's own events (kernels, copies), not the operations and ranges that issued them
        kernels = [e for e in events if e.device_type == DeviceType.CUDA and not e.key.startswith("block:")]
        out["card_busy_ms_per_step"] = sum(e.self_device_time_total for e in kernels) / 1e3 / steps
        out["kernels_per_step"] = sum(e.count for e in kernels) / steps
        out["card_ms_per_step"] = [{"name": e.key[:80], "calls_per_step": e.count / steps,
                                    "ms_per_step": e.self_device_time_total / 1e3 / steps}
                                   for e in sorted(kernels, key=lambda e: -e.self_device_time_total)[:top]]
    return out


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--device", default="cuda")
    parser.add_argument("--worlds", type=int, default=16)
    parser.add_argument("--steps", type=int, default=20)
    parser.add_argument("--warmup", type=int, default=200)
    parser.add_argument("--top", type=int, default=40)
    args = parser.parse_args()
    check_counts(parser, args, worlds=1, steps=1, warmup=0, top=1)
    cuda = args.device.startswith("cuda")
    activities = [ProfilerActivity.CPU] + ([ProfilerActivity.CUDA] if cuda else [])
    result = {"device": torch.cuda.get_device_name() if cuda else "cpu", "worlds": args.worlds}
    for name, (step, start) in _missions(args.worlds, args.device).items():
        start()
        rng = np.random.default_rng(0)
        for _ in tqdm(range(args.warmup), desc=f"{name} warm-up", unit="step"):
            step(rng.uniform(-1, 1, (args.worlds, 3)))
        t0 = time.perf_counter()
        for _ in range(args.steps):                   # unprofiled: the rate
            step(rng.uniform(-1, 1, (args.worlds, 3)))
        rate = args.steps * args.worlds / (time.perf_counter() - t0)
        with profile(activities=activities) as prof:
            t0 = time.perf_counter()
            for _ in range(args.steps):
                step(rng.uniform(-1, 1, (args.worlds, 3)))
            if cuda:
                torch.cuda.synchronize()
            profiled = 1e3 * (time.perf_counter() - t0) / args.steps
        result[name] = {"agent_steps_per_s": rate, "profiled_ms_per_step": profiled,
                        **_summary(prof, args.steps, args.top, cuda)}
        result[name]["blocks_ms_per_step"] = {e.key[6:]: e.cpu_time_total / 1e3 / args.steps for e in prof.key_averages()
                                              if e.key.startswith("block:") and e.device_type == DeviceType.CPU}
    print(json.dumps(result, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
