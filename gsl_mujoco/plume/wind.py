"""Eulerian stable-fluids wind solver (paper Sec. II-A, Eqs. (momentum) and (incompressibility)), batched over worlds.

One fluid step (operator splitting, Stable Fluids):

1. OU mean wind. Each world's mean wind vector m (at the reference height) follows an exact
   Ornstein-Uhlenbeck update around mu = (S cos(phi), S sin(phi), 0): horizontal components with
   (ou_kappa_uv, ou_sigma_uv), vertical with (ou_kappa_w, ou_sigma_w). Random numbers come from
   wp.rand_init(seed, step counter) on the device, so a seed fixes the gusts and step() has no
   host->device copies (CUDA-graph capturable).
2. Advection (u.grad)u: semi-Lagrangian, RK2 backtrace, trilinear sampling. Viscosity nu lap(u)
   (cfg.viscosity > 0 only): VISCOSITY_JACOBI_SWEEPS Jacobi sweeps of the implicit step.
3. Forcing f (one fused kernel): u relaxes toward the power-law shear profile times the OU vector,
   U(z) = (z / z_ref)^alpha_s m, at rate 1 / forcing_timescale (exact exponential relaxation,
   u += (1 - e^{-dt/T_f}) (U - u), stable for any dt); then ground drag in the lowest n cells,
   u *= 1 - c (1 - k/n), k = 0 at the ground; then u = 0 inside obstacles.
4. Helmholtz-Hodge projection (Eq. (incompressibility)): L p = D u solved by red-black SOR
   (cfg.sor_iterations sweeps, cfg.sor_omega), warm-started from the previous pressure, then
   u <- u - A G p. Boundary conditions (paper): homogeneous Neumann pressure and zero normal
   flux on obstacle faces and the ground (w = 0 at z = 0), Dirichlet p = 0 with free outflow on
   the 4 lateral faces and the sky. Operators: see wind_kernels.py.

Wind direction phi is the direction the wind blows toward, counter-clockwise from +x.
"Divergence" (divergence()) is the divergence of the Rhie-Chow face fluxes of (u, p), the
quantity the projection drives to zero; divergence(rhie_chow=False) is that of the plain face
means of u.
"""
from __future__ import annotations

import copy
import math
import time

import numpy as np
import warp as wp

from ..config import ConfigError, PlumeConfig, check_obstacles
from ..config._validate import check_int, check_range
from ..warp_util import resolve_device
from . import wind_kernels as K
from . import advection_cpu, forcing_cpu
from . import projection_cpu as CPU

# Projections applied by reset() to the forced initial field, each cfg.sor_iterations sweeps
# warm-started from the last (ours: on 64x32x32 with 3 spheres, 4 cut the flux divergence 87x,
# 16 cut it 5500x and the plain face-mean divergence 23x; ~0.2 s per reset on one loaded CPU thread).
RESET_PROJECTIONS = 16
# Jacobi sweeps of the implicit viscosity step when cfg.viscosity > 0 (ours: nu dt / h^2 << 1 here).
VISCOSITY_JACOBI_SWEEPS = 4


class WindField:
    """Batched wind u(x, t) on the collocated grid of grid.py, arrays (nworld, nx, ny, nz).

    Attributes: velocity (vec3 [m/s]), pressure (float, kinematic pressure times dt [m^2/s]),
    solid (int32, 1 inside obstacles), obstacles (vec4 (nworld, max_obstacles)), obstacle_counts
    (int32 (nworld,)), h (vec3 cell size [m]), nworld, cfg, device. With profile=True, step() fills
    last_timings with ms per phase {"advection" (incl. the OU update and viscosity), "forcing",
    "projection", "total"}, synchronising the device between phases (the GPU layout without viscosity
    advects and forces in one pass: "advection" holds both, "forcing" 0). layout: the launch layout,
    "cpu" or "gpu" (default: the device's); the two give the same numbers. sor_block_threads and
    sor_cluster_blocks (GPU layout): a world's SOR is solved by a cluster of that many blocks (1..8;
    sm_90+ cards only, 1 on the CPU and older cards) of that many threads (32..1024, a multiple of
    32); the same numbers, see _sor_solve.
    """

    def __init__(self, cfg: PlumeConfig, nworld: int = 1, device: str = "cpu", profile: bool = False,
                 layout: str | None = None, sor_block_threads: int = K.SOR_BLOCK_THREADS,
                 sor_cluster_blocks: int = K.SOR_CLUSTER_BLOCKS):
        if not isinstance(cfg, PlumeConfig):
            raise ConfigError(f"cfg = {cfg!r} must be a PlumeConfig")
        if isinstance(nworld, bool) or int(nworld) != nworld or nworld < 1:
            raise ConfigError(f"nworld = {nworld!r} must be an integer >= 1")
        self.cfg = cfg
        self.nworld = int(nworld)
        self.device = resolve_device(device)
        self.profile = bool(profile)
        self.last_timings: dict = {}
        check_int("sor_block_threads", sor_block_threads, 32, 1024)
        if sor_block_threads % 32:
            raise ConfigError(f"sor_block_threads = {sor_block_threads} must be a multiple of 32 (a GPU warp)")
        self.sor_block_threads = int(sor_block_threads)
        check_int("sor_cluster_blocks", sor_cluster_blocks, 1, 8)
        nx, ny, nz = cfg.grid
        self.shape = (self.nworld, nx, ny, nz)
        dx, dy, dz = cfg.cell_size
        self.h = wp.vec3(dx, dy, dz)
        self._inv_h = wp.vec3(1.0 / dx, 1.0 / dy, 1.0 / dz)
        self._inv_h2 = wp.vec3(1.0 / dx**2, 1.0 / dy**2, 1.0 / dz**2)
        dev = self.device
        W = self.nworld
        self.velocity = wp.zeros(self.shape, dtype=wp.vec3, device=dev)
        self._scratch = wp.zeros(self.shape, dtype=wp.vec3, device=dev)
        self._scratch2 = wp.zeros(self.shape, dtype=wp.vec3, device=dev)
        self.pressure = wp.zeros(self.shape, dtype=float, device=dev)
        self._rhs = wp.zeros(self.shape, dtype=float, device=dev)
        self.solid = wp.zeros(self.shape, dtype=wp.int32, device=dev)
        self._mask = wp.zeros(self.shape, dtype=wp.int32, device=dev)   # face kinds, wind_kernels doc
        self.obstacles = wp.zeros((W, cfg.max_obstacles), dtype=wp.vec4, device=dev)
        self.obstacle_counts = wp.zeros(W, dtype=wp.int32, device=dev)
        self._seeds = wp.zeros(W, dtype=wp.int32, device=dev)
        self._counter = wp.zeros(W, dtype=wp.int32, device=dev)
        self._target = wp.zeros(W, dtype=wp.vec3, device=dev)
        self._mean = wp.zeros(W, dtype=wp.vec3, device=dev)
        self._res_sum = wp.zeros(W, dtype=float, device=dev)
        self._res_cells = wp.zeros(W, dtype=float, device=dev)
        # launch layout. "cpu": a whole column along z per thread (amortises per-thread cost), and the
        # advection, the forcing and the projection of a world in one thread, as native loops
        # (advection_cpu.py, forcing_cpu.py, projection_cpu.py); "gpu": one cell per thread, the
        # SOR solve a cluster of blocks per world
        layout = layout or ("cpu" if self.device == "cpu" else "gpu")
        if layout not in ("cpu", "gpu"):
            raise ConfigError(f"layout = {layout!r} is not one of ['cpu', 'gpu']")
        if layout == "cpu" and self.device != "cpu":
            raise ConfigError(f"layout = 'cpu' runs on device 'cpu' only (device = {self.device!r})")
        self._cpu_layout = layout == "cpu"
        self._per = nz if self._cpu_layout else 1
        self._kernels = K.step_kernels(nx, ny, nz, self._per)       # launched over self._threads() threads
        # a cluster of blocks shares a world on an sm_90+ card only (H100, H200): the CPU runs a block's
        # threads as fibers, one block at a time, and older cards have no clusters (their blocks could
        # not wait for each other), so there one block solves a world
        clusters = dev != "cpu" and wp.get_device(dev).arch >= 90
        self.sor_cluster_blocks = int(sor_cluster_blocks) if clusters else 1
        self._sor = None if self._cpu_layout else K.sor_kernels(nx, ny, nz, self.sor_block_threads,
                                                                self.sor_cluster_blocks)
        # the SOR's colour-split scratch: the CPU layout's (projection_cpu) or the GPU's groups of 4 cells (wind_kernels)
        self._inv_diag = wp.zeros(self.shape, dtype=float, device=dev)
        self._sor_split = (CPU if self._cpu_layout else K).sor_scratch(W, cfg.grid, dev)
        # GPU layout without viscosity (the fused advection and forcing): the projection's correction
        # writes the new velocity into _scratch2 (which only the viscosity's sweeps use otherwise) and
        # the two swap (flip), so a step never writes the field it starts from: PlumeWorld reads that
        # field while a step is in flight without keeping a copy of it
        self.double_buffered = not self._cpu_layout and cfg.viscosity == 0.0
        self.parity = 0                                 # flips so far, mod 2
        # per level k: power-law factor (z_k / z_ref)^alpha_s and ground-drag factor 1 - c (1 - k/n)
        z = (np.arange(nz) + 0.5) * dz
        k = np.arange(nz)
        n = cfg.ground_drag_cells
        drag = np.where(k < n, 1.0 - cfg.ground_drag * (1.0 - k / max(n, 1)), 1.0)
        self._shear = wp.array((z / cfg.reference_height) ** cfg.shear_exponent, dtype=float, device=dev)
        self._drag = wp.array(drag, dtype=float, device=dev)
        self._no_drag = wp.ones(nz, dtype=float, device=dev)
        self._is_reset = False

    # ------------------------------------------------------------------------------------------
    def reset(self, seeds, obstacles, counts, mean_speed=None, direction=None) -> None:
        """Start an episode in every world: obstacles, mean wind, forced profile, projected."""
        W, M = self.nworld, self.cfg.max_obstacles
        seeds = _as_array("seeds", seeds, (W,), np.int64)
        counts = _as_array("counts", counts, (W,), np.int64)
        obstacles = np.asarray(obstacles, dtype=float)
        if obstacles.ndim != 3 or obstacles.shape[0] != W or obstacles.shape[2] != 4:
            raise ConfigError(f"obstacles has shape {obstacles.shape}; expected (nworld={W}, K, 4) "
                              f"rows (cx, cy, cz, radius)")
        if obstacles.shape[1] > M:
            raise ConfigError(f"obstacles has K = {obstacles.shape[1]} slots per world, more than "
                              f"max_obstacles = {M}")
        for w in range(W):
            if not 0 <= counts[w] <= obstacles.shape[1]:
                raise ConfigError(f"counts[{w}] = {counts[w]} is outside the allowed range "
                                  f"[0, {obstacles.shape[1]}] (K obstacle rows, max_obstacles = {M})")
            check_obstacles(obstacles[w, :counts[w]], self.cfg.domain, field_name=f"obstacles[{w}]")
        if np.any((seeds < -2**31) | (seeds >= 2**31)):
            raise ConfigError(f"seeds = {seeds.tolist()} must fit in int32")
        if mean_speed is None:
            speed = np.full(W, self.cfg.mean_wind_speed)
        else:
            speed = _as_array("mean_speed", mean_speed, (W,), float)
            for w in range(W):
                check_range(f"mean_speed[{w}]", speed[w], 0.0, 30.0)
        if direction is not None:
            phi = _as_array("direction", direction, (W,), float)
            if not np.all(np.isfinite(phi)):
                raise ConfigError(f"direction = {phi.tolist()} must be finite [rad]")
        elif self.cfg.wind_direction_deg is not None:
            phi = np.full(W, math.radians(self.cfg.wind_direction_deg))
        else:
            phi = np.array([np.random.default_rng([int(s) & 0xFFFFFFFF, 0x57494E44]).uniform(0.0, 2 * np.pi)
                            for s in seeds])

        slots = np.zeros((W, M, 4), dtype=np.float32)
        slots[:, :obstacles.shape[1]] = obstacles
        self.obstacles.assign(slots)
        self.obstacle_counts.assign(counts.astype(np.int32))
        self._seeds.assign(seeds.astype(np.int32))
        self._counter.zero_()
        mu = np.stack([speed * np.cos(phi), speed * np.sin(phi), np.zeros(W)], axis=1).astype(np.float32)
        self._target.assign(mu)
        self._mean.assign(mu)
        wp.launch(K.mark_solid, dim=self.shape, inputs=[self.obstacles, self.obstacle_counts, self.h],
                  outputs=[self.solid], device=self.device)
        wp.launch(K.mark_faces, dim=self.shape, inputs=[self.solid], outputs=[self._mask], device=self.device)
        wp.launch(K.sor_inverse_diagonal, dim=self.shape, inputs=[self._mask, self._inv_h2],
                  outputs=[self._inv_diag], device=self.device)
        if self._cpu_layout:
            wp.launch(CPU.sor_split_static, dim=self.nworld, inputs=[self._mask, self._inv_diag, *self._sor_split],
                      device=self.device)
        else:
            wp.launch(self._sor.split_static, dim=self._split_threads(),
                      inputs=[self._mask, self._inv_diag, *self._sor_split], device=self.device)
        self.velocity.zero_()
        self.pressure.zero_()
        self._force(self.velocity, 1.0, self._no_drag)    # u = forced power-law profile, 0 in obstacles
        for _ in range(RESET_PROJECTIONS):
            self._project(self.velocity)
        self._is_reset = True

    def step(self, dt: float | None = None) -> None:
        """One fluid step of every world (see the module doc); dt defaults to cfg.fluid_dt [s]."""
        if not self._is_reset:
            raise RuntimeError("WindField.step() called before reset()")
        dt = self.cfg.fluid_dt if dt is None else dt
        check_range("dt", dt, 0.0, None, lo_open=True)
        cfg = self.cfg
        t0 = self._tick()
        rk2 = int(cfg.advection_order == 2)
        relax = -math.expm1(-dt / cfg.forcing_timescale)
        decay = wp.vec3(math.exp(-cfg.ou_kappa_uv * dt), math.exp(-cfg.ou_kappa_uv * dt),
                        math.exp(-cfg.ou_kappa_w * dt))
        noise = wp.vec3(_ou_noise(cfg.ou_kappa_uv, cfg.ou_sigma_uv, dt),
                        _ou_noise(cfg.ou_kappa_uv, cfg.ou_sigma_uv, dt),
                        _ou_noise(cfg.ou_kappa_w, cfg.ou_sigma_w, dt))
        wp.launch(K.ou_mean_wind, dim=self.nworld, inputs=[self._seeds, self._counter, self._target,
                                                           self._mean, decay, noise], device=self.device)
        if self.double_buffered:
            # GPU without viscosity: advection and forcing in one pass into the scratch field, and the
            # projection's correction writes the other velocity buffer from it (the same values, one
            # pass less)
            wp.launch(self._kernels.advect_force, dim=self._threads(),
                      inputs=[self.velocity, self.solid, self.h, dt, rk2, self._mean, self._shear, self._drag, relax],
                      outputs=[self._scratch], device=self.device)
            t1 = t2 = self._tick()
            self._project(self._scratch, out=self._scratch2)
            self.flip()
        else:
            if self._cpu_layout:                                  # one native loop per world
                wp.launch(advection_cpu.advect_planes, dim=self.nworld,
                          inputs=[self.velocity, self.solid, self.h, dt, rk2], outputs=[self._scratch],
                          device=self.device)
            else:
                wp.launch(self._kernels.advect, dim=self._threads(),
                          inputs=[self.velocity, self.solid, self.h, dt, rk2], outputs=[self._scratch],
                          device=self.device)
            advected = self._diffuse(dt) if cfg.viscosity > 0.0 else self._scratch
            t1 = self._tick()
            self._force(advected, relax, self._drag)
            t2 = self._tick()
            self._project(self.velocity)
        t3 = self._tick()
        if self.profile:
            self.last_timings = {"advection": 1e3 * (t1 - t0), "forcing": 1e3 * (t2 - t1),
                                 "projection": 1e3 * (t3 - t2), "total": 1e3 * (t3 - t0)}

    def flip(self, times: int = 1) -> None:
        """Swap velocity and its second buffer `times` times (double_buffered only; else nothing): what
        a step does after its correction, and what a replay of captured steps leaves to the host."""
        if self.double_buffered and times % 2:
            self.velocity, self._scratch2 = self._scratch2, self.velocity
            self.parity ^= 1

    # the arrays with one entry per world (views of them make worlds())
    _PER_WORLD = ("velocity", "_scratch", "_scratch2", "pressure", "_rhs", "solid", "_mask", "obstacles",
                  "obstacle_counts", "_seeds", "_counter", "_target", "_mean", "_res_sum", "_res_cells",
                  "_inv_diag")

    def worlds(self, lo: int, hi: int) -> "WindField":
        """The worlds lo..hi-1 as a WindField that shares this one's memory (views of every per-world
        array): stepping it steps those worlds only, with the same bits (the kernels work per world).
        PlumeWorld steps a share of the worlds per CPU thread this way."""
        if not (isinstance(lo, int) and isinstance(hi, int) and 0 <= lo < hi <= self.nworld):
            raise ConfigError(f"worlds({lo!r}, {hi!r}): need integers 0 <= lo < hi <= nworld = {self.nworld}")
        part = copy.copy(self)
        for name in self._PER_WORLD:
            setattr(part, name, getattr(self, name)[lo:hi])
        part._sor_split = tuple(a[lo:hi] for a in self._sor_split)
        part.nworld = hi - lo
        part.shape = (part.nworld, *self.shape[1:])
        part.last_timings = {}
        return part

    # ------------------------------------------------------------------------------------------
    def mean_wind(self) -> np.ndarray:
        """Current OU mean wind vector at the reference height, (nworld, 3) [m/s]."""
        return self._mean.numpy().astype(np.float64)

    def divergence(self, rhie_chow: bool = True) -> np.ndarray:
        """Discrete divergence per cell [1/s], (nworld, nx, ny, nz), 0 in obstacles (diagnostic).

        rhie_chow=True: of the Rhie-Chow face fluxes (what the projection zeroes, = b - L p right
        after a solve); False: of the plain face means of the cell velocities."""
        out = wp.zeros(self.shape, dtype=float, device=self.device)
        if rhie_chow:
            wp.launch(K.divergence_rhie_chow, dim=self.shape,
                      inputs=[self.velocity, self.pressure, self._mask, self._inv_h],
                      outputs=[out], device=self.device)
        else:
            wp.launch(self._kernels.divergence, dim=self._threads(), inputs=[self.velocity, self._mask, self._inv_h],
                      outputs=[out], device=self.device)
        return out.numpy().astype(np.float64)

    def pressure_residual(self) -> np.ndarray:
        """RMS over fluid cells of b - L p of the last Poisson solve, (nworld,) [1/s] (diagnostic)."""
        self._res_sum.zero_()
        self._res_cells.zero_()
        wp.launch(K.poisson_residual, dim=self.shape,
                  inputs=[self.pressure, self._rhs, self._mask, self.solid, self._inv_h2],
                  outputs=[self._res_sum, self._res_cells], device=self.device)
        return np.sqrt(self._res_sum.numpy() / np.maximum(self._res_cells.numpy(), 1.0)).astype(np.float64)

    # ------------------------------------------------------------------------------------------
    def _force(self, src: wp.array, relax: float, keep: wp.array) -> None:
        """self.velocity <- forced, dragged (per-level factors keep), obstacle-zeroed src (may alias)."""
        if self._cpu_layout:
            wp.launch(forcing_cpu.force_planes, dim=self.nworld,
                      inputs=[src, self._mean, self.solid, self._shear, keep, relax], outputs=[self.velocity],
                      device=self.device)
            return
        wp.launch(self._kernels.force, dim=self._threads(),
                  inputs=[src, self._mean, self.solid, self._shear, keep, relax], outputs=[self.velocity],
                  device=self.device)

    def _diffuse(self, dt: float) -> wp.array:
        """Implicit viscosity of the advected field self._scratch by Jacobi sweeps; returns the
        buffer holding the result (self.velocity is free as a buffer until _force writes it)."""
        alpha = wp.vec3(*(self.cfg.viscosity * dt / hh**2 for hh in self.cfg.cell_size))
        u0 = cur = self._scratch
        for n in range(VISCOSITY_JACOBI_SWEEPS):
            nxt = (self._scratch2, self.velocity)[n % 2]
            wp.launch(self._kernels.diffuse_jacobi, dim=self._threads(), inputs=[u0, cur, self.solid, alpha],
                      outputs=[nxt], device=self.device)
            cur = nxt
        return cur

    def _project(self, src: wp.array, out: wp.array | None = None) -> None:
        """Helmholtz-Hodge projection of src into out (default self.velocity): b = D src, red-black SOR
        on L p = b from the last p, out = src - A G p (the CPU layout runs each as one native loop per
        world, projection_cpu.py, in place: src and out must be self.velocity there)."""
        cfg, dev = self.cfg, self.device
        out = self.velocity if out is None else out
        if self._cpu_layout:                          # Warp runs CPU threads serially anyway
            wp.launch(CPU.divergence_planes, dim=self.nworld, inputs=[src, self._mask, self._inv_h],
                      outputs=[self._rhs], device=dev)
            self._sor_solve(cfg.sor_iterations)
            wp.launch(CPU.subtract_gradient_planes, dim=self.nworld,
                      inputs=[self.velocity, self.pressure, self._mask, self._inv_h], device=dev)
            return
        wp.launch(self._kernels.divergence, dim=self._threads(), inputs=[src, self._mask, self._inv_h],
                  outputs=[self._rhs], device=dev)
        self._sor_solve(cfg.sor_iterations)
        wp.launch(self._kernels.subtract_gradient, dim=self._threads(),
                  inputs=[src, self.pressure, self._mask, self._inv_h], outputs=[out], device=dev)

    def _sor_solve(self, iterations: int) -> None:
        """`iterations` red-black SOR sweeps of L p = b (p = self.pressure, b = self._rhs) from the p it
        holds, in the colour-split layout: one native loop per world on the CPU, on a GPU one launch of
        sor_kernels' solve, a cluster of blocks per world that splits p and b, sweeps and merges p back.
        The split arrays a sweep reads (13 B per cell, 0.85 MB per world at 64x32x32) stay in the card's
        L2 (50 MB on an H100) for a few dozen worlds only, and the card runs as many worlds at once as
        clusters fit: 16-33 (docs/ROOFLINE.md section 22)."""
        cfg, dev = self.cfg, self.device
        if self._cpu_layout:
            wp.launch(CPU.sor_solve_planes, dim=self.nworld,
                      inputs=[self.pressure, self._rhs, self._mask, *self._sor_split,
                              self._inv_h2, cfg.sor_omega, iterations], device=dev)
            return
        wp.launch(self._sor.solve, dim=self.nworld * self._sor.threads, block_dim=self._sor.block,
                  inputs=[self.pressure, self._rhs, *self._sor_split, self._inv_h2, cfg.sor_omega, iterations],
                  device=dev)

    def _split_threads(self) -> int:
        """Threads of the flat launch of sor_kernels' split_static: the 8 cells of both colours of a
        group each."""
        nx, ny, nz = self.cfg.grid
        return self.nworld * nx * ny * K.sor_groups(nz)

    def _threads(self) -> int:
        """Threads of a flat launch of the step kernels: nworld nx ny (nz / per)."""
        nx, ny, nz = self.cfg.grid
        return self.nworld * nx * ny * (nz // self._per)

    def _tick(self) -> float:
        if self.profile:
            wp.synchronize_device(self.device)
        return time.perf_counter()


def _ou_noise(kappa: float, sigma: float, dt: float) -> float:
    """Std of the exact OU increment over dt: sigma sqrt((1 - e^{-2 kappa dt}) / (2 kappa))."""
    if kappa == 0.0:
        return sigma * math.sqrt(dt)
    return sigma * math.sqrt(-math.expm1(-2.0 * kappa * dt) / (2.0 * kappa))


def _as_array(name: str, value, shape: tuple, dtype) -> np.ndarray:
    """A numpy array of the given shape, or ConfigError naming the field."""
    arr = np.asarray(value)
    if arr.shape != shape:
        raise ConfigError(f"{name} has shape {arr.shape}; expected {shape} (one entry per world)")
    if dtype is np.int64:
        if not np.issubdtype(arr.dtype, np.integer):
            raise ConfigError(f"{name} = {arr.tolist()} must be integers")
        return arr.astype(np.int64)
    try:
        return arr.astype(float)
    except (TypeError, ValueError):
        raise ConfigError(f"{name} = {value!r} must be numbers") from None
