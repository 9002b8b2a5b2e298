"""Every Warp module that a GPU run launches on CUDA compiles for the H100/H200's sm_90 with NVRTC,
which Warp's wheel carries: a CUDA-only compile error shows here, on a machine without a GPU (the
CPU tests compile the same kernels with Clang). The native modules (`forward_native`, `w1_native`,
`barriers_native`) are CPU-only by design and not listed. The fluid step's kernels, made per grid,
find their cells without integer division."""
import importlib

import pytest
import warp as wp

from gsl_mujoco.benchmarks._ptx import counts, entry_bodies
from gsl_mujoco.plume import wind_kernels
from gsl_mujoco.warp_util import init_warp

init_warp()
pytestmark = pytest.mark.skipif(90 not in wp.get_cuda_supported_archs(), reason="NVRTC cannot target sm_90 here")

CUDA_MODULES = [
    "gsl_mujoco.plume.wind_kernels",          # the fluid step (also replayed as a CUDA graph)
    "gsl_mujoco.plume.puffs",                 # the puffs and their concentration
    "gsl_mujoco.plume.world",                 # wind sampled at the drones
    "gsl_mujoco.estimation.forward_kernels",  # the estimators' forward model and fused MLE scores
    "gsl_mujoco.estimation.mle_device",       # the MLE's search on the card
    "gsl_mujoco.estimation.kl",               # the KL mismatch detector
    "gsl_mujoco.estimation.particle_filter_device",   # the particle filter's weighing
    "gsl_mujoco.philox",                      # the per-world random streams
    "gsl_mujoco.planning.emgr_device",        # the planner's choice and its eigenvalues (sym3)
    "gsl_mujoco.vehicle.mjwarp_backend",      # the quadrotors under MuJoCo Warp
]


@pytest.mark.parametrize("name", CUDA_MODULES)
def test_module_compiles_for_sm90(name, tmp_path):
    module = importlib.import_module(name)
    wp.compile_aot_module(module, arch=90, module_dir=str(tmp_path))
    assert list(tmp_path.glob("*.sm90.cubin")) or list(tmp_path.glob("*.ptx")), f"{name}: no CUDA binary written"


def test_fluid_step_kernels_compile_and_divide_only_on_warps_untaken_branch(tmp_path):
    """The flat launches of step_kernels and sor_kernels (the paper's 64x32x32 grid) keep only the 2
    integer divisions of Warp's launch_coord branch for coord_mult > 1; a 4-D launch had 8-14. The
    SOR's solve, a cluster of blocks per world, finds its groups by shifts, waits at cluster barriers
    (sm_90) between half-sweeps, and holds its two moves and the half-sweep of a group of 4 cells in
    under 1 500 PTX instructions (bench/kernel_instructions.py)."""
    sor = wind_kernels.sor_kernels(64, 32, 32, 1024, 8)
    per_grid = [wind_kernels.step_kernels(64, 32, 32, 1).advect.module, sor.solve.module]
    entries = {}
    for module in per_grid:
        for path in wp.compile_aot_module(module, arch=90, module_dir=str(tmp_path), use_ptx=True):
            text = path.read_text()
            entries.update(entry_bodies(text))
            if "sor_" in path.name:
                assert ".reqnctapercluster 8" in text or ".explicitcluster" in text, "no cluster in the solve's PTX"
    assert len(entries) == 8
    assert {name: counts(lines)["integer_divisions"] for name, lines in entries.items()} == dict.fromkeys(entries, 2)
    (solve,) = [lines for name, lines in entries.items() if "solve" in name]
    assert sum("barrier.cluster.wait" in line for line in solve) == 3      # after the split, after each colour
    assert counts(solve)["instructions"] < 1500                              # 1 382 in session 23
