"""The benchmarks' block timer charges a block with the device work it queued (sync before the clock);
the rollout benchmark's policy repeats from run to run."""
import time

import numpy as np

from gsl_mujoco.timing import BlockTimer
from gsl_mujoco.warp_util import device_sync


def test_sync_time_is_charged_to_the_block_that_queued_the_work():
    calls = []

    def slow_device():          # stands in for waiting on queued GPU kernels
        calls.append(1)
        time.sleep(0.05)

    timer = BlockTimer(True, sync=slow_device)
    with timer("plume"):
        pass
    with timer("sensor"):
        pass
    assert len(calls) == 2
    assert timer.seconds["plume"] >= 0.05 and timer.seconds["sensor"] >= 0.05


def test_a_disabled_timer_neither_syncs_nor_records():
    calls = []
    timer = BlockTimer(False, sync=lambda: calls.append(1))
    with timer("plume"):
        pass
    assert not calls and not timer.seconds


def test_cpu_kernels_need_no_sync():
    assert device_sync("cpu") is None


def test_hotspots_rank_functions_by_their_own_time_per_step():
    import cProfile
    import time

    from gsl_mujoco.benchmarks._common import hotspots

    def busy():
        t = time.perf_counter()
        while time.perf_counter() - t < 0.02:
            pass

    def step():
        busy()
        sum(range(1000))

    profile = cProfile.Profile()
    profile.enable()
    for _ in range(4):
        step()
    profile.disable()
    rows = hotspots(profile, steps=4, top=3)
    assert len(rows) == 3
    assert rows[0]["own_ms_per_step"] >= rows[1]["own_ms_per_step"] >= rows[2]["own_ms_per_step"]
    by_name = {r["function"]: r for r in hotspots(profile, steps=4, top=50)}
    assert by_name["busy"]["calls_per_step"] == 1.0
    assert by_name["step"]["cumulative_ms_per_step"] >= 20.0 > by_name["step"]["own_ms_per_step"]


def test_the_benchmark_policy_repeats_and_leaves_the_torch_rng_alone():
    """gsl bench rollout's policy (random SAC weights, for its cost) is drawn from a seed: two builds
    act alike, so two runs fly the same steps; another seed gives another policy; the caller's torch
    RNG stream is untouched."""
    import torch

    from gsl_mujoco.benchmarks.rollout import policy_forward

    obs = np.random.default_rng(0).uniform(-1, 1, (5, 15)).astype(np.float32)
    torch.manual_seed(123)
    expected_next = torch.rand(3)
    torch.manual_seed(123)
    a, b, c = policy_forward("cpu", 5)(obs), policy_forward("cpu", 5)(obs), policy_forward("cpu", 5, seed=1)(obs)
    np.testing.assert_array_equal(a, b)
    assert not np.allclose(a, c)
    assert torch.equal(torch.rand(3), expected_next)


def test_run_mission_reports_the_cost_outside_the_plume():
    """The ceiling if the plume were free: the step's wall time less the plume block, per drone."""
    from gsl_mujoco.benchmarks._common import run_mission
    from gsl_mujoco.mission import Mission

    m = Mission("stage1", nplume=2, drones_per_plume=2, vehicle="kinematic", profile=True)
    res = run_mission(m, steps=3, warmup=2)
    per_step = 1e3 * res["wall_s"] / res["steps"]
    assert 0 < res["ms_per_step"]["plume"] < per_step
    np.testing.assert_allclose(res["ms_per_agent_step_outside_plume"] * 4, per_step - res["ms_per_step"]["plume"])
    assert res["agent_steps_per_s_if_plume_free"] > res["agent_steps_per_s"]
