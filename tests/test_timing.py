"""The benchmarks' block timer charges a block with the device work it queued (sync before the clock)."""
import time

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
