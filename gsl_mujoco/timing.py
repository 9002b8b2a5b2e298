"""Per-block wall-clock accounting for the benchmarks (off by default: then it costs a no-op).

GPU kernels run asynchronously: without a synchronisation at the end of each block, the time of the
plume's kernels would be charged to whichever later block first waits for the device (on the H100
runs before this was added, the sensor's read-back). A timer given ``sync`` calls it before reading
the clock.
"""
from __future__ import annotations

import time
from collections import defaultdict
from contextlib import contextmanager


class BlockTimer:
    """``with timer("mle"): ...`` adds the block's seconds to timer.seconds["mle"] when enabled."""

    def __init__(self, enabled: bool = False, sync=None):
        self.enabled = enabled
        self.sync = sync
        self.seconds: dict = defaultdict(float)

    @contextmanager
    def __call__(self, name: str):
        if not self.enabled:
            yield
            return
        t0 = time.perf_counter()
        try:
            yield
        finally:
            if self.sync is not None:
                self.sync()
            self.seconds[name] += time.perf_counter() - t0

    def reset(self) -> None:
        self.seconds.clear()

    def ms_per_step(self, steps: int) -> dict:
        return {k: 1e3 * v / max(steps, 1) for k, v in sorted(self.seconds.items())}
