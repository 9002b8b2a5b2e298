"""Missions in worker processes: Warp's CPU kernels run on one thread, so on a CPU with several cores
the plume worlds are split across processes that step in parallel (issue: many worlds at once).

``MissionWorkers`` has the part of Mission's interface that GSLVectorEnv uses (``reset``, ``step``,
``reseed``, ``nworld``); each worker owns a contiguous block of plume worlds, with the same
per-world seeds it would have in one process, so the results do not depend on the worker count.
"""
from __future__ import annotations

import contextlib
import multiprocessing as mp
import os
import time

import numpy as np

# Each worker owns one core: its numpy (OpenBLAS) and OpenMP pools get one thread, so that helper
# threads of one worker do not compete for (or spin on) the core of another.
ONE_THREAD = {name: "1" for name in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")}

# How long a worker polls its pipe for the next command before it blocks [s]. The workers step in
# lockstep, so each waits every step for the slowest; a core that sleeps through that wait runs
# the next step slower (measured on this project's 2-core VM, two missions of 8 plume worlds x 8
# drones in lockstep: 172 and 197 ms per step when waiting blocked, 149 and 163 when polling, 158
# and 174 running free). Past the spin the worker blocks, so a long pause (a learner's update) costs
# at most this much of a core.
SPIN_S = 0.05


def _next_command(conn, spin_s: float):
    """The next (cmd, arg) from the parent: polled for spin_s seconds, then waited for."""
    deadline = time.perf_counter() + spin_s
    while not conn.poll() and time.perf_counter() < deadline:
        pass
    return conn.recv()


def _serve(conn, kwargs: dict, seeds) -> None:
    from ..mission import Mission

    mission = Mission(seeds=seeds, **kwargs)
    while True:
        try:
            cmd, arg = _next_command(conn, SPIN_S)
        except EOFError:          # the parent is gone: nothing more to do
            return
        if cmd == "reset":
            conn.send(mission.reset())
        elif cmd == "step":
            conn.send(mission.step(arg))
        elif cmd == "reseed":
            mission.reseed(seeds=arg)
            conn.send(None)
        elif cmd == "close":
            conn.close()
            return


@contextlib.contextmanager
def child_environment(values: dict):
    """os.environ with `values` set while processes are started (a spawned child reads its thread
    counts when it imports numpy), restored afterwards; variables the user set are left as they are."""
    added = {k: v for k, v in values.items() if k not in os.environ}
    os.environ.update(added)
    try:
        yield
    finally:
        for k in added:
            os.environ.pop(k, None)


def plume_seeds(seed: int, nplume: int) -> np.ndarray:
    """One int seed per plume world, derived from one seed (the same for any number of workers)."""
    return np.random.SeedSequence(int(seed)).generate_state(nplume).astype(np.int64) & 0x7FFFFFFF


def _merge(parts: list) -> tuple:
    """Concatenate the workers' (obs, reward, terminated, truncated, info) along the drone axis."""
    obs, rew, term, trunc = (np.concatenate([p[i] for p in parts]) for i in range(4))
    info = {}
    for key in parts[0][4]:
        values = [p[4][key] for p in parts]
        if isinstance(values[0], dict):
            info[key] = {k: np.concatenate([v[k] for v in values]) for k in values[0]}
        else:
            info[key] = np.concatenate(values)
    return obs, rew, term, trunc, info


class MissionWorkers:
    """`workers` processes, each running a Mission over its share of `nplume` plume worlds."""

    def __init__(self, workers: int, nplume: int, seed: int = 0, **mission_kwargs):
        if not 1 <= workers <= nplume:
            raise ValueError(f"workers = {workers} must lie in [1, nplume = {nplume}]")
        self.blocks = np.array_split(np.arange(nplume), workers)
        dpp = int(mission_kwargs.get("drones_per_plume", 1))
        self.nworld = nplume * dpp
        self._drones = [len(b) * dpp for b in self.blocks]
        seeds = plume_seeds(seed, nplume)
        ctx = mp.get_context("spawn")          # Warp and MuJoCo are not fork-safe
        self.conns, self.procs = [], []
        for block in self.blocks:
            parent, child = ctx.Pipe()
            kw = dict(mission_kwargs, nplume=len(block))
            proc = ctx.Process(target=_serve, args=(child, kw, seeds[block]), daemon=True)
            with child_environment(ONE_THREAD):
                proc.start()
            self.conns.append(parent)
            self.procs.append(proc)

    def reseed(self, seed: int = 0, seeds=None) -> None:
        seeds = plume_seeds(seed, sum(len(b) for b in self.blocks)) if seeds is None else np.asarray(seeds)
        for conn, block in zip(self.conns, self.blocks):
            conn.send(("reseed", seeds[block]))
        for conn in self.conns:
            conn.recv()

    def reset(self) -> np.ndarray:
        for conn in self.conns:
            conn.send(("reset", None))
        return np.concatenate([conn.recv() for conn in self.conns])

    def step(self, actions) -> tuple:
        actions = np.asarray(actions)
        start = 0
        for conn, n in zip(self.conns, self._drones):
            conn.send(("step", actions[start:start + n]))
            start += n
        return _merge([conn.recv() for conn in self.conns])

    def close(self) -> None:
        for conn, proc in zip(self.conns, self.procs):
            try:
                conn.send(("close", None))
            except (BrokenPipeError, OSError):
                pass
            proc.join(timeout=5)
