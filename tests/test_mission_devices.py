"""A Mission on CUDA (the estimators there too) gives the same episodes with the plume's step
overlapped. Skipped where no CUDA device exists (CI); run on a GPU machine (bench/gpu_lean_rollout.sh)."""
import numpy as np
import pytest
import warp as wp

from gsl_mujoco.config import PlumeConfig, stage_config
from gsl_mujoco.mission import Mission
from gsl_mujoco.warp_util import init_warp

init_warp()
pytestmark = pytest.mark.skipif(not wp.is_cuda_available(), reason="no CUDA device")


def test_cuda_mission_with_the_plume_overlapped_changes_nothing_bit_for_bit():
    task = stage_config("stage3").replace(search_steps=25, tracking_steps=20, plume_warmup_steps=60)
    actions = np.random.default_rng(4).uniform(-1, 1, size=(70, 8, 3))
    runs = []
    for overlap in (False, True):
        m = Mission(task, nplume=4, drones_per_plume=2, seed=7, plume_period=45, device="cuda",
                    plume_cfg=PlumeConfig(grid=(32, 16, 16), puff_capacity=256), overlap_plume=overlap,
                    autonomy_overrides={"forward.backend": "warp"})
        out = [m.reset()]
        for a in actions:
            obs, reward, terminated, truncated, info = m.step(a)
            out += [obs, reward, terminated, truncated, info["theta_hat"], m.source]
        assert m.plume.in_flight == overlap
        runs.append(out)
    assert sum(np.sum(x) for x in runs[0][4::6]) >= 8                # time-outs and the re-sampling
    for a, b in zip(*runs):
        np.testing.assert_array_equal(a, b)


def test_the_priority_stream_runs_its_work_between_the_work_before_and_after_it():
    """warp_util.priority_stream: inside, torch's and Warp's current stream is one stream of high
    priority; its kernels see what was queued before the block, and work after the block sees theirs."""
    import torch

    from gsl_mujoco.warp_util import priority_stream, torch_stream

    x = torch.zeros(1 << 24, device="cuda")
    for _ in range(20):
        x += 1.0                                      # queued before the block, on torch's stream
    with priority_stream("cuda:0"):
        inner = torch.cuda.current_stream()
        assert inner.priority < 0
        assert wp.get_stream("cuda:0").cuda_stream == inner.cuda_stream == torch_stream("cuda:0").cuda_stream
        x *= 3.0
    assert torch.cuda.current_stream().priority == 0
    assert bool(torch.all(x == 60.0))
