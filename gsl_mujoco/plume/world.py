"""The plume world (paper Sec. II): stable-fluids wind + Lagrangian puffs + the source + a clock.

One control step (cfg.control_dt): the source drifts (Stage 3 only), the puffs move in the current
wind and are released on schedule from where the source is at their release time, then the wind
takes cfg.fluid_substeps fluid steps. Everything per step stays on the Warp device.

The drones never change the gas, so a caller may start the next step before it is done reading the
present one: step_async() keeps a copy of what the queries read (wind, puffs, source), starts the
step (a worker thread on the CPU, a stream of its own on a GPU) and returns; queries read the copy
until finish(). The results are those of step(), bit for bit.
"""
from __future__ import annotations

import math
import os
from concurrent.futures import Future, ThreadPoolExecutor

import numpy as np
import warp as wp

from ..config import ConfigError, PlumeConfig, check_obstacles
from ..warp_util import resolve_device
from .grid import sample_vec3
from .puffs import PointBuffer, PuffSet, derive_seeds, push_out
from .wind import WindField
from .wind_kernels import SOR_BLOCK_THREADS, SOR_CLUSTER_BLOCKS

# The source drifts horizontally only (ours: sources sit on or near the ground, z in [0, 12] m, where
# a vertical OU walk would mostly be reflected at the ground; the paper gives no axis).
DRIFT_AXES = (1.0, 1.0, 0.0)
# Salt of the drift's RNG stream, independent of the puffs' and the wind's (ours).
DRIFT_SEED_SALT = 0xD81F_7A11


def cpu_threads() -> int:
    """Threads for the CPU plume: OMP_NUM_THREADS when set (worker processes set 1, one core each),
    else the cores this process may run on."""
    env = os.environ.get("OMP_NUM_THREADS", "")
    if env.isdigit() and int(env) > 0:
        return int(env)
    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)


@wp.kernel
def _drift_kernel(pos: wp.array(dtype=wp.vec3), home: wp.array(dtype=wp.vec3),
                  seeds: wp.array(dtype=wp.int32), step: int, decay: float, noise: float,
                  axes: wp.vec3, domain: wp.vec3, obstacles: wp.array2d(dtype=wp.vec4),
                  counts: wp.array(dtype=wp.int32)):
    """Exact OU transition theta <- theta_0 + e^{-k dt} (theta - theta_0) + s eta per drifting axis,
    then clamped into the domain and pushed out of obstacles."""
    w = wp.tid()
    st = wp.rand_init(seeds[w], step)
    ex = wp.randn(st)
    ey = wp.randn(st)
    ez = wp.randn(st)
    h = home[w]
    d = pos[w] - h
    q = h + wp.cw_mul(axes, decay * d + noise * wp.vec3(ex, ey, ez)) + wp.cw_mul(wp.vec3(1.0) - axes, d)
    q = wp.vec3(wp.clamp(q[0], 0.0, domain[0]), wp.clamp(q[1], 0.0, domain[1]),
                wp.clamp(q[2], 0.0, domain[2]))
    pos[w] = push_out(q, obstacles, counts, w)


@wp.kernel
def _wind_at_kernel(velocity: wp.array4d(dtype=wp.vec3), h: wp.vec3, points: wp.array2d(dtype=wp.vec3),
                    out: wp.array2d(dtype=wp.vec3)):
    w, p = wp.tid()
    out[w, p] = sample_vec3(velocity, w, points[w, p], h)


@wp.kernel
def _probe_kernel(velocity: wp.array4d(dtype=wp.vec3), h: wp.vec3, points: wp.array2d(dtype=wp.vec3),
                  conc: wp.array2d(dtype=float), out: wp.array2d(dtype=wp.vec4)):
    """out[w, p] = (the wind at the point, its concentration): both readings in one array."""
    w, p = wp.tid()
    u = sample_vec3(velocity, w, points[w, p], h)
    out[w, p] = wp.vec4(u[0], u[1], u[2], conc[w, p])


class SourceDrift:
    """Stage 3 moving source: d theta = -theta_OU (theta - theta_0) dt + sigma_OU dW (paper IV-D, V-A)
    on the axes of DRIFT_AXES, seeded per world; ``position`` is a Warp vec3 array (nworld,)."""

    def __init__(self, cfg: PlumeConfig, nworld: int = 1, device: str = "cpu"):
        self.cfg = cfg
        self.nworld = int(nworld)
        self.device = resolve_device(device)
        self.position = wp.zeros(self.nworld, dtype=wp.vec3, device=self.device)
        self._home = wp.zeros(self.nworld, dtype=wp.vec3, device=self.device)
        self._seeds = wp.zeros(self.nworld, dtype=wp.int32, device=self.device)
        self._obstacles = self._counts = None
        self._steps = 0
        self._host = None           # position as float64 on the host, until the next step moves it

    def reset(self, seeds, sources, obstacles: wp.array, counts: wp.array) -> None:
        """Start at sources (nworld,3), the OU mean; obstacles/counts are the wind's Warp arrays (on
        this drift's device: its kernel reads them)."""
        for name, array in (("obstacles", obstacles), ("counts", counts)):
            if str(array.device) != self.device:
                raise ConfigError(f"{name} is on device {str(array.device)!r}; SourceDrift runs on {self.device!r} "
                                  f"and needs its arrays there")
        self._seeds.assign(derive_seeds(seeds, DRIFT_SEED_SALT))
        src = np.asarray(sources, np.float32).reshape(self.nworld, 3)
        self._home.assign(src)
        self.position.assign(src)
        self._host = src.astype(np.float64)
        self._obstacles, self._counts = obstacles, counts
        self._steps = 0

    def step(self, dt: float) -> None:
        k, s = self.cfg.drift_theta, self.cfg.drift_sigma
        decay = math.exp(-k * dt)
        noise = s * math.sqrt(dt) if k == 0.0 else s * math.sqrt(-math.expm1(-2.0 * k * dt) / (2.0 * k))
        wp.launch(_drift_kernel, dim=self.nworld, device=self.device, inputs=[
            self.position, self._home, self._seeds, self._steps, decay, noise, wp.vec3(*DRIFT_AXES),
            wp.vec3(*self.cfg.domain), self._obstacles, self._counts])
        self._steps += 1
        self._host = None

    def numpy(self) -> np.ndarray:
        """position (nworld, 3) float64 [m]; copied from the device only after a step moved it (a
        source that does not drift is never read back)."""
        if self._host is None:
            self._host = self.position.numpy().astype(np.float64)
        return self._host.copy()


class PlumeWorld:
    """WindField + PuffSet + source (OU drift when cfg.source_drift) + clock, for nworld worlds.
    sor_solver: (threads per block, blocks per cluster) that solve a world's SOR on a card (WindField's
    sor_block_threads, sor_cluster_blocks; None: wind_kernels' defaults); layout: WindField's (None:
    the device's); the same numbers."""

    def __init__(self, cfg: PlumeConfig, nworld: int = 1, device: str = "cpu", profile: bool = False,
                 graph: bool = True, threads: int | None = None, sor_solver: tuple | None = None,
                 layout: str | None = None):
        self.cfg = cfg
        self.nworld = int(nworld)
        self.device = resolve_device(device)
        block, cluster = sor_solver or (SOR_BLOCK_THREADS, SOR_CLUSTER_BLOCKS)
        self.wind = WindField(cfg, self.nworld, self.device, profile=profile, layout=layout,
                              sor_block_threads=block, sor_cluster_blocks=cluster)
        self.puffs = PuffSet(cfg, self.nworld, self.device)
        self.drift = SourceDrift(cfg, self.nworld, self.device)
        self._buffers = PointBuffer(self.nworld, self.device)
        self._steps = 0
        self._seeds = np.zeros(self.nworld, np.int64)
        # The fluid steps of a control step (fixed shapes and arguments) replay as one graph, captured
        # at the first step after the kernels are loaded (on CUDA a CUDA graph, on the CPU Warp's API
        # capture, replayed in C++ without Python's per-launch cost); not while profiling.
        self._use_graph = graph and not profile
        self._graphs = None
        # On the CPU the fluid steps of a control step replay as one graph per share of the worlds, the
        # shares in parallel threads (Warp releases the GIL in a CPU replay; the worlds are independent,
        # so the bits do not depend on the number of threads). threads: None = cpu_threads().
        if threads is not None and (isinstance(threads, bool) or not isinstance(threads, int) or threads < 1):
            raise ConfigError(f"threads = {threads!r} must be an integer >= 1 (or None: one per core)")
        n = 1 if self.device != "cpu" or not self._use_graph else min(self.nworld, threads or cpu_threads())
        self._shares = [(int(b[0]), int(b[-1]) + 1)                     # world ranges, one per thread
                        for b in np.array_split(np.arange(self.nworld), n)]
        self._pool = ThreadPoolExecutor(n - 1, thread_name_prefix="plume") if n > 1 else None
        self._kept = None                  # the state queries read while a step is in flight
        self._in_flight = None             # the step_async() not yet finished: a Future or a stream
        self._overlap_worker = None        # CPU: the thread that runs it
        self._overlap_stream = None        # GPU: the stream it runs on

    def reset(self, seeds, sources, obstacles, counts, mean_speed=None, direction=None) -> None:
        """New episode: seeds int (nworld,), sources (nworld,3) [m] inside the domain and outside every
        obstacle, obstacles (nworld,K,4) rows (cx,cy,cz,r), counts (nworld,), wind as in WindField."""
        src = np.asarray(sources, np.float64)
        if src.shape != (self.nworld, 3):
            raise ConfigError(f"sources has shape {src.shape}, expected ({self.nworld}, 3)")
        obs = np.asarray(obstacles, np.float64)
        cnt = np.asarray(counts).reshape(-1)
        if obs.ndim != 3 or obs.shape[0] != self.nworld or obs.shape[2] != 4 or cnt.shape != (self.nworld,):
            raise ConfigError(f"obstacles {obs.shape} / counts {cnt.shape}: expected ({self.nworld}, K, 4) "
                              f"and ({self.nworld},)")
        for w in range(self.nworld):
            self.cfg.check_source(tuple(src[w]), f"sources[{w}]")
            check_obstacles(obs[w, :int(cnt[w])], self.cfg.domain, source=tuple(src[w]),
                            field_name=f"obstacles[{w}]")
        self.finish()
        self.wind.reset(seeds, obs, cnt, mean_speed=mean_speed, direction=direction)
        self.drift.reset(seeds, src, self.wind.obstacles, self.wind.obstacle_counts)
        self.puffs.reset(seeds, self.drift.position)
        self._seeds = np.asarray(seeds, np.int64).reshape(self.nworld).copy()
        self._steps = 0

    def step(self) -> None:
        """Advance every world by one control step cfg.control_dt."""
        self.finish()
        self._advance()

    def step_async(self) -> None:
        """Start step() and return before it is done; until finish(), concentration(), wind_at() and
        source read a copy of the state from before the step. The step that first builds the fluid
        graphs runs at once (a CPU capture records every launch of the process)."""
        self.finish()
        self._kept = self._kept or _KeptState(self)
        self._kept.take(self)
        if self._graphs is None:
            self._advance()
            self._in_flight = Future()
            self._in_flight.set_result(None)
        elif self.device == "cpu":
            self._overlap_worker = self._overlap_worker or ThreadPoolExecutor(1, thread_name_prefix="plume-step")
            self._in_flight = self._overlap_worker.submit(self._advance)
        else:
            stream = self._step_stream()
            stream.wait_stream(wp.get_stream(self.device))        # after the copies and the reads so far
            with wp.ScopedStream(stream, sync_enter=False):
                self._advance()
            self._in_flight = stream

    def finish(self) -> None:
        """Wait for the step started by step_async() (nothing if none); queries read its result after."""
        flight, self._in_flight = self._in_flight, None
        if flight is None:
            return
        if isinstance(flight, wp.Stream):
            wp.get_stream(self.device).wait_stream(flight)        # the device waits, not the host
        else:
            flight.result()

    def __del__(self):
        # a step in flight must not outlive the arrays it writes (on a GPU their frees queue after it)
        if getattr(self, "_in_flight", None) is not None:
            try:
                self.finish()
            except RuntimeError as error:     # at interpreter exit the step's thread pools are shut down
                if "shutdown" not in str(error):
                    raise

    @property
    def in_flight(self) -> bool:
        """Whether a step_async() is not finished yet."""
        return self._in_flight is not None

    def _step_stream(self) -> wp.Stream:
        """A non-blocking CUDA stream (torch's kind), so that the step waits for nothing queued on the
        legacy default stream, where torch's kernels go."""
        if self._overlap_stream is None:
            import torch
            self._overlap_stream = wp.stream_from_torch(torch.cuda.Stream(device=self.device))
        return self._overlap_stream

    def _advance(self) -> None:
        cfg = self.cfg
        moving = cfg.source_drift
        if moving:
            self.drift.step(cfg.control_dt)
        self.puffs.step(cfg.control_dt, self.wind, self.drift.position if moving else None)
        if self._graphs is None and self._use_graph and self._steps > 0:
            self._graphs = self._capture()
        if self._graphs is None:                          # the first step loads the kernels
            self._fluid_steps(self.wind)
        else:                                             # the first share in this thread
            graphs = self._graphs[self.wind.parity]
            others = [self._pool.submit(wp.capture_launch, g) for g in graphs[1:]]
            wp.capture_launch(graphs[0])
            for done in others:
                done.result()
            self.wind.flip(self.cfg.fluid_substeps)       # the buffers the replayed steps swapped
        self._steps += 1

    def _capture(self) -> dict:
        """The fluid steps of a control step as graphs, one per share of the worlds, for each parity of
        the wind's double buffer that a control step starts from (both when it flips an odd number of
        times; nothing is run)."""
        graphs = {}
        flips = self.cfg.fluid_substeps if self.wind.double_buffered else 0
        for _ in range(2 if flips % 2 else 1):
            graphs[self.wind.parity] = []
            for lo, hi in self._shares:
                with wp.ScopedCapture(device=self.device) as capture:
                    self._fluid_steps(self.wind.worlds(lo, hi))
                graphs[self.wind.parity].append(capture.graph)
            self.wind.flip(flips)
        return graphs

    def _fluid_steps(self, wind: WindField) -> None:
        for _ in range(self.cfg.fluid_substeps):
            wind.step(self.cfg.fluid_dt)

    @property
    def _puffs_now(self) -> PuffSet:
        """The puffs the queries read: the copy while a step is in flight."""
        return self._kept.puffs if self.in_flight else self.puffs

    @property
    def _velocity_now(self) -> wp.array:
        """The wind field the queries read: the copy while a step is in flight."""
        return self._kept.velocity if self.in_flight else self.wind.velocity

    def concentration(self, points) -> np.ndarray:
        """C at points (nworld,P,3) -> (nworld,P) [kg/m^3], Eq. (puff_conc_final)."""
        return self._puffs_now.concentration(points)

    def wind_at(self, points) -> np.ndarray:
        """Trilinear wind u at points (nworld,P,3) -> (nworld,P,3) [m/s]."""
        pts = self._buffers.points(points)
        out = self._buffers.get("wind", pts.shape[1], wp.vec3)
        wp.launch(_wind_at_kernel, dim=pts.shape, device=self.device, inputs=[self._velocity_now, self.wind.h, pts, out])
        return out.numpy().astype(np.float64)

    def probe(self, points) -> tuple:
        """(concentration(points), wind_at(points)), the same numbers, from one upload of the points
        and one download: the sensor's two readings of a control step."""
        pts = self._buffers.points(points)
        out = self._buffers.get("probe", pts.shape[1], wp.vec4)
        wp.launch(_probe_kernel, dim=pts.shape, device=self.device,
                  inputs=[self._velocity_now, self.wind.h, pts, self._puffs_now.concentration_on_device(pts), out])
        packed = out.numpy().astype(np.float64)
        return np.ascontiguousarray(packed[..., 3]), np.ascontiguousarray(packed[..., :3])

    def puff_snapshot(self, world: int = 0) -> dict:
        """PuffSet.snapshot of the puffs now (the copy while a step is in flight)."""
        return self._puffs_now.snapshot(world)

    @property
    def source(self) -> np.ndarray:
        """Where each world's source is now, (nworld,3) [m]."""
        return self._kept.source.copy() if self.in_flight else self.drift.numpy()

    @property
    def time(self) -> float:
        """Seconds since reset: integer step count times control_dt."""
        return self.steps * self.cfg.control_dt

    @property
    def steps(self) -> int:
        """Control steps since reset (not counting one in flight)."""
        return self._kept.steps if self.in_flight else self._steps

    @property
    def seeds(self) -> np.ndarray:
        return self._seeds.copy()


class _KeptState:
    """A copy of what the queries read (wind velocity, puffs, source), taken by step_async(). A
    double-buffered wind field whose control step is one fluid step never writes the velocity it
    starts from, so that field is kept by reference, without a copy (on a GPU 0.79 MB a world at
    64x32x32: 6.4 GB of copying a step at 8 192 worlds)."""

    PUFF_ARRAYS = ("pos", "age", "active", "mass")

    def __init__(self, world: PlumeWorld):
        self._by_reference = world.wind.double_buffered and world.cfg.fluid_substeps == 1
        self._copy = None if self._by_reference else wp.empty_like(world.wind.velocity)
        self.velocity = None
        self.puffs = PuffSet(world.cfg, world.nworld, world.device)
        self.source = None
        self.steps = 0

    def take(self, world: PlumeWorld) -> None:
        if self._by_reference:
            self.velocity = world.wind.velocity
        else:
            wp.copy(self._copy, world.wind.velocity)
            self.velocity = self._copy
        for name in self.PUFF_ARRAYS:
            wp.copy(getattr(self.puffs, name), getattr(world.puffs, name))
        self.source = world.drift.numpy()
        self.steps = world.steps
