"""Static instruction counts of the GPU fluid step's kernels, without a GPU:
``python bench/kernel_instructions.py [--arch 90] [--grid 64,32,32]`` prints JSON.

Warp compiles the GPU layout's kernels (wind_kernels.step_kernels and sor_kernels) to PTX for the
given SM architecture with NVRTC, which ships in warp-lang's wheel. Per kernel: PTX instructions of
its forward entry, and among them integer divisions and remainders (each tens of instructions in
SASS; a 64-bit one is emulated), loads and stores, and the instructions per cell (a thread of the
step kernels handles one cell on a GPU). The SOR's solve loops over a world's groups, so its count is
that of its loop bodies (the two moves of 8 cells and the half-sweep of a group of 4) and their
bookkeeping. Only instructions are counted, not how often a branch runs them; docs/ROOFLINE.md
sections 18, 19 and 22 compare the counts before and after the flat launches, the SOR's groups of 4
cells and its cluster per world.
"""
import argparse
import json
import tempfile

import warp as wp

from gsl_mujoco.benchmarks._ptx import counts, entry_bodies
from gsl_mujoco.plume import wind_kernels as K
from gsl_mujoco.warp_util import init_warp


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--arch", type=int, default=90, help="SM architecture (90: H100 and H200)")
    parser.add_argument("--grid", default="64,32,32", help="nx,ny,nz of the plume grid")
    args = parser.parse_args()
    init_warp()                                   # quiet: stdout carries the JSON only
    try:
        nx, ny, nz = (int(v) for v in args.grid.split(","))
        if min(nx, ny, nz) < 1:
            raise ValueError
    except ValueError:
        parser.error(f"--grid = {args.grid!r}: expected three positive integers nx,ny,nz (e.g. 64,32,32)")
    if args.arch not in wp.get_cuda_supported_archs():
        parser.error(f"--arch = {args.arch}: NVRTC here compiles for {sorted(wp.get_cuda_supported_archs())}")
    sor = K.sor_kernels(nx, ny, nz, K.SOR_BLOCK_THREADS, K.SOR_CLUSTER_BLOCKS)
    modules = {"step_kernels": K.step_kernels(nx, ny, nz, 1).advect.module, "sor_kernels": sor.solve.module}
    result = {"arch": f"sm_{args.arch}", "grid": [nx, ny, nz], "warp": wp.__version__, "kernels": {}}
    with tempfile.TemporaryDirectory() as tmp:
        for group, module in modules.items():
            for path in wp.compile_aot_module(module, arch=args.arch, module_dir=tmp, use_ptx=True):
                for name, lines in entry_bodies(path.read_text()).items():
                    kernel = name.split("__locals__")[-1].split("_cuda_kernel")[0].rsplit("_", 1)[0]
                    row = counts(lines)
                    if group == "step_kernels":
                        row.update(instructions_per_cell=row["instructions"])
                    result["kernels"][f"{group}.{kernel}"] = row
    print(json.dumps(result, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
