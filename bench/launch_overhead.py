"""The host's time a kernel launch costs: ``python bench/launch_overhead.py [--device cpu|cuda]
[--calls 20000]`` prints JSON.

One small kernel of five arguments (three arrays, two scalars; 16 threads), launched through
wp.launch with the torch tensors wrapped by wp.from_torch (the estimators before session 26), through
wp.launch with wp.arrays made once, and through gsl_mujoco.warp_launch.launch with new tensors at
every call or the same ones. On a card the launches are queued without waiting (a sync at the end
only), so the figures are the host's microseconds per launch, not the kernel's.
"""
import argparse
import json
import platform
import time

import torch
import warp as wp

from gsl_mujoco.config import ConfigError
from gsl_mujoco.warp_launch import launch
from gsl_mujoco.warp_util import device_sync, resolve_device


@wp.kernel
def _scale(points: wp.array2d(dtype=wp.vec3d), rows: wp.array(dtype=wp.int64), scale: wp.float64, shift: int,
           out: wp.array(dtype=wp.float64)):
    i = wp.tid()
    out[i] = scale * points[rows[i], 0][0] + wp.float64(shift)


def per_call(fn, calls: int, sync) -> float:
    """Microseconds of the host per call of fn (after a warm-up call), the queue drained at the end."""
    fn()
    if sync:
        sync()
    start = time.perf_counter()
    for _ in range(calls):
        fn()
    if sync:
        sync()
    return (time.perf_counter() - start) / calls * 1e6


def main() -> int:
    parser = argparse.ArgumentParser(description="The host's microseconds per launch of one small kernel, four ways (JSON).")
    parser.add_argument("--device", default="cpu", help="cpu, cuda or cuda:N")
    parser.add_argument("--calls", type=int, default=20000, help="launches timed per way")
    args = parser.parse_args()
    if args.calls < 1:
        parser.error(f"--calls {args.calls}: give at least 1")
    try:
        device = resolve_device(args.device)
    except ConfigError as error:
        parser.error(f"--device: {error}")
    dev = torch.device(device)
    points = torch.zeros((16, 4, 3), dtype=torch.float64, device=dev)
    rows = torch.arange(16, device=dev)
    out = torch.zeros(16, dtype=torch.float64, device=dev)
    arrays = [wp.from_torch(points, dtype=wp.vec3d), wp.from_torch(rows), wp.from_torch(out)]
    sync = device_sync(device)
    cases = {
        "wp.launch, wp.from_torch at each call": lambda: wp.launch(
            _scale, dim=16, inputs=[wp.from_torch(points, dtype=wp.vec3d), wp.from_torch(rows), 2.0, 1,
                                    wp.from_torch(out)], device=device),
        "wp.launch, wp.arrays made once": lambda: wp.launch(
            _scale, dim=16, inputs=[arrays[0], arrays[1], 2.0, 1, arrays[2]], device=device),
        "warp_launch.launch, new views at each call": lambda: launch(
            _scale, 16, [points[:], rows[:], 2.0, 1, out[:]], device),
        "warp_launch.launch, the same tensors": lambda: launch(_scale, 16, [points, rows, 2.0, 1, out], device),
    }
    result = {"device": device, "calls": args.calls, "host": platform.processor() or platform.machine(),
              "gpu": torch.cuda.get_device_name(dev) if dev.type == "cuda" else None,
              "us_per_launch": {name: round(per_call(fn, args.calls, sync), 2) for name, fn in cases.items()}}
    print(json.dumps(result, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
