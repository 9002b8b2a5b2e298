"""``gsl bench TARGET``: run one benchmark of gsl_mujoco.benchmarks and print (and store) its JSON."""
from __future__ import annotations

import argparse
import json
import platform
import sys
import time
from pathlib import Path

NAME = "bench"
HELP = "run a benchmark (plume, env, autonomy, rollout, ...) and print its JSON"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    from .. import benchmarks
    from ..cli import discover

    sub = parser.add_subparsers(dest="target", metavar="TARGET", required=True)
    for module in discover(benchmarks):
        p = sub.add_parser(module.NAME, help=module.HELP, description=module.HELP,
                           formatter_class=argparse.ArgumentDefaultsHelpFormatter)
        p.add_argument("--json", type=Path, default=None, help="also write the JSON to this file")
        module.add_arguments(p)
        p.set_defaults(_bench=module.run)


def machine_info() -> dict:
    """Where a benchmark ran, stored with every result."""
    import os

    info = {"python": platform.python_version(), "machine": platform.machine(),
            "cpus": os.cpu_count(), "time": time.strftime("%Y-%m-%dT%H:%M:%S"), **cpu_info()}
    try:
        import torch

        if torch.cuda.is_available():
            info["gpu"] = torch.cuda.get_device_name(0)
    except ImportError:
        pass
    return info


def cpu_info(path: Path = Path("/proc/cpuinfo")) -> dict:
    """The CPU's model and widest vector extension (Linux /proc/cpuinfo; empty elsewhere): the native
    CPU loops are compiled for the host (-march=native), so CPU timings depend on both."""
    try:
        text = path.read_text()
    except OSError:
        return {}
    fields = dict(line.split(":", 1) for line in text.splitlines()[:40] if ":" in line)
    fields = {k.strip(): v.strip() for k, v in fields.items()}
    flags = set(fields.get("flags", "").split())
    simd = next((name for name in ("avx512f", "avx2", "sse4_2") if name in flags), None)
    return {"cpu_model": fields.get("model name"), "simd": simd}


def run(args) -> int:
    from gsl_mujoco.atomic import atomic_write_json

    # A benchmark of several runs hands each partial result to args.save_partial, so that a run cut
    # short (a time limit, a lost GPU machine) keeps what it measured in --json, marked "partial".
    host = machine_info()
    args.save_partial = lambda partial: args.json is not None and atomic_write_json(
        args.json, {"host": host, **partial, "partial": True})
    result = args._bench(args)
    result.setdefault("host", host)
    print(json.dumps(result, indent=2, sort_keys=True))
    if args.json is not None:
        atomic_write_json(args.json, result)
        print(f"wrote {args.json}", file=sys.stderr)
    return 0
