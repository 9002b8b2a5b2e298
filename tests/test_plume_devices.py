"""CPU and CUDA give the same plume, and the CUDA-graph replay equals eager stepping.
Skipped where no CUDA device exists (CI); run on a GPU machine (see bench/gpu_run.sh)."""
import dataclasses

import numpy as np
import pytest
import warp as wp

from gsl_mujoco.config import PlumeConfig
from gsl_mujoco.plume import WindField
from gsl_mujoco.plume.world import PlumeWorld
from gsl_mujoco.warp_util import init_warp

init_warp()
pytestmark = pytest.mark.skipif(not wp.is_cuda_available(), reason="no CUDA device")

CFG = PlumeConfig(grid=(32, 16, 16), puff_capacity=256)
OBSTACLES = np.array([[[100.0, 60.0, 10.0, 10.0], [180.0, 40.0, 8.0, 8.0]]])
SOURCE = np.array([[60.0, 64.0, 5.0]])


def run(device, steps=40, **kw):
    w = PlumeWorld(CFG, 1, device, **kw)
    w.reset([3], SOURCE, OBSTACLES, [2], direction=[0.3])
    for _ in range(steps):
        w.step()
    probe = SOURCE[:, None, :] + np.array([[[10.0, 0.0, 2.0], [30.0, 5.0, 5.0], [60.0, -5.0, 10.0]]])
    return w.wind.velocity.numpy(), w.concentration(probe), w


def test_cpu_and_cuda_agree():
    u_cpu, c_cpu, _ = run("cpu")
    u_gpu, c_gpu, _ = run("cuda")
    np.testing.assert_allclose(u_gpu, u_cpu, atol=1e-4 * np.abs(u_cpu).max())
    np.testing.assert_allclose(c_gpu, c_cpu, rtol=1e-3, atol=1e-9)


def test_cuda_graph_replay_equals_eager_steps():
    u_graph, c_graph, w = run("cuda", graph=True)
    u_eager, c_eager, _ = run("cuda", graph=False)
    assert w._graphs is not None
    np.testing.assert_array_equal(u_graph, u_eager)
    np.testing.assert_array_equal(c_graph, c_eager)


@pytest.mark.parametrize("graph", [False, True])
def test_cuda_sor_solvers_agree_bit_for_bit(graph):
    """The threads that solve a world's SOR (sor_block_threads x sor_cluster_blocks: one block that
    waits at __syncthreads, or a cluster of 2 to 8 blocks on several SMs that wait at cluster
    barriers between half-sweeps, each thread one group or several) change only who updates which
    cells, so the fields are the same bit for bit, eagerly and replayed from a graph; a missing or
    leaky barrier would let a half-sweep read cells of the same sweep. test_cpu_and_cuda_agree
    compares the default with the CPU."""
    fields = []
    for block, cluster in ((1024, 1), (1024, 8), (128, 2), (256, 4), (96, 8)):
        wind = WindField(CFG, 5, "cuda", sor_block_threads=block, sor_cluster_blocks=cluster)
        wind.reset([1, 2, 3, 4, 5], np.repeat(OBSTACLES, 5, axis=0), [2, 1, 0, 2, 1],
                   direction=[0.3, 1.0, 2.0, 4.0, 5.0])
        wind.step()
        if graph:
            with wp.ScopedCapture(device=wind.device) as capture:
                for _ in range(9):
                    wind.step()
            wp.capture_launch(capture.graph)
        else:
            for _ in range(9):
                wind.step()
        fields.append((wind.velocity.numpy(), wind.pressure.numpy()))
    for velocity, pressure in fields[1:]:
        np.testing.assert_array_equal(fields[0][0], velocity)
        np.testing.assert_array_equal(fields[0][1], pressure)


def test_cuda_step_async_reads_the_present_until_finish_then_equals_step():
    """On CUDA step_async() runs the step on a stream of its own after the copy it keeps: the reads
    in flight see the state before it (the drifting source too), and after finish() the state is
    step()'s, bit for bit."""
    cfg = dataclasses.replace(CFG, source_drift=True, drift_sigma=0.5)
    ahead, plain = (PlumeWorld(cfg, 2, "cuda") for _ in range(2))
    probe = SOURCE[:, None, :] + np.random.default_rng(0).uniform([0, -20, -4], [80, 20, 10], size=(2, 16, 3))
    read = lambda w: (w.concentration(probe), w.wind_at(probe), w.source)
    for w in (ahead, plain):
        w.reset([3, 4], np.repeat(SOURCE, 2, axis=0), np.repeat(OBSTACLES, 2, axis=0), [2, 1], direction=[0.3, 1.0])
        for _ in range(20):
            w.step()
    for _ in range(10):
        before = read(plain)
        ahead.step_async()
        for a, b in zip(read(ahead), before):
            np.testing.assert_array_equal(a, b)
        plain.step()
        ahead.finish()
        for a, b in zip(read(ahead), read(plain)):
            np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(ahead.wind.velocity.numpy(), plain.wind.velocity.numpy())
