"""Per-block wall-clock accounting for the benchmarks (off by default: then it costs a no-op)."""
from __future__ import annotations

import time
from collections import defaultdict
from contextlib import contextmanager


class BlockTimer:
    """``with timer("mle"): ...`` adds the block's seconds to timer.seconds["mle"] when enabled."""

    def __init__(self, enabled: bool = False):
        self.enabled = enabled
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
            self.seconds[name] += time.perf_counter() - t0

    def reset(self) -> None:
        self.seconds.clear()

    def ms_per_step(self, steps: int) -> dict:
        return {k: 1e3 * v / max(steps, 1) for k, v in sorted(self.seconds.items())}
