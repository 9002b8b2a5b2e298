"""Warp kernels of the stable-fluids wind solver (paper Sec. II-A); the class lives in wind.py.

Discretisation (collocated, cell-centred grid of grid.py). Every face of a fluid cell is one of:

* FLUID  - between two fluid cells: face velocity = mean of the two cell velocities, pressure
  gradient (p_b - p_a) / h.
* CLOSED - touching an obstacle cell or the ground z = 0: zero normal flux (u = 0 in obstacles,
  w = 0 at the ground) and zero pressure gradient (homogeneous Neumann, dp/dn = 0).
* OPEN   - the 4 lateral faces and the sky: free outflow, face velocity = the boundary cell's value
  (zero gradient) and Dirichlet p = 0 on the face itself (ghost pressure -p).

Divergence D (net face outflow per volume), face gradient G and the compact 7-point Laplacian
L = D G are built from these faces (finite volumes). Cell velocities are corrected with A G p, the
mean of the two face gradients per axis (Rhie-Chow / approximate projection). "Divergence" in the
diagnostics is that of the Rhie-Chow face fluxes F = mean(u + A G p) - G p; right after a solve
it equals the Poisson residual b - L p. The plain face means of the corrected cell velocities keep
part of their divergence (the cell-to-cell checkerboard modes that A G cannot reach; one
projection removes ~80% around obstacles), which the interpolation of the advection damps.

Each cell stores a face mask, built once per reset: bit d set if face d is FLUID, bit 8 + d if it
is OPEN (d = 0:-x 1:+x 2:-y 3:+y 4:-z 5:+z); 0 in obstacle cells. A fluid cell whose faces are all
closed also has mask 0: it has no flux, no divergence and is never updated.

The step's kernels are made per grid (step_kernels, sor_kernels) and launched flat, the grid's sizes
compiled in. The pointwise ones handle `per` consecutive cells along z per thread: a whole column on
the CPU, where Warp runs threads serially and per-thread cost dominates simple kernels, one cell on a
GPU. For the same reason the CPU runs the projection of a world (divergence, all SOR sweeps, gradient
correction) in one thread as native vectorised loops (projection_cpu.py), a GPU a world's whole SOR
solve in one launch by a cluster of blocks (sor_kernels' solve, a thread per group of 4 cells of a
colour, sweep_group); both do the same updates in the same order, with the same arithmetic, each in
its colour-split layout (split_part's, sor_scratch's). The pointwise operators' cells are
native_cells' C++, which both layouts run.
"""
from __future__ import annotations

import functools
from types import SimpleNamespace

import warp as wp

from .grid import inside_obstacle
from .native_cells import advect_cell, advect_force_cell, divergence_cell, force_cell, subtract_gradient_cell

wp.set_module_options({"enable_backward": False, "optimization_level": 3})

OPEN_SHIFT = wp.constant(8)


# ----------------------------------------------------------------------------------------------
# helpers
# ----------------------------------------------------------------------------------------------
@wp.func
def cell_centre(i: int, j: int, k: int, h: wp.vec3) -> wp.vec3:
    return wp.vec3((float(i) + 0.5) * h[0], (float(j) + 0.5) * h[1], (float(k) + 0.5) * h[2])


@wp.func
def bit(m: int, d: int) -> float:
    return float((m >> d) & 1)


@wp.func
def fluid_minus(m: int) -> wp.vec3:
    """1 per axis where the face on the - side is FLUID."""
    return wp.vec3(bit(m, 0), bit(m, 2), bit(m, 4))


@wp.func
def fluid_plus(m: int) -> wp.vec3:
    return wp.vec3(bit(m, 1), bit(m, 3), bit(m, 5))


@wp.func
def open_minus(m: int) -> wp.vec3:
    return wp.vec3(bit(m, OPEN_SHIFT), bit(m, OPEN_SHIFT + 2), bit(m, OPEN_SHIFT + 4))


@wp.func
def open_plus(m: int) -> wp.vec3:
    return wp.vec3(bit(m, OPEN_SHIFT + 1), bit(m, OPEN_SHIFT + 3), bit(m, OPEN_SHIFT + 5))


@wp.func
def p_minus(p: wp.array4d(dtype=float), w: int, i: int, j: int, k: int) -> wp.vec3:
    """Pressure of the - neighbour per axis (index clamped; masked out where not FLUID)."""
    return wp.vec3(p[w, wp.max(i - 1, 0), j, k], p[w, i, wp.max(j - 1, 0), k], p[w, i, j, wp.max(k - 1, 0)])


@wp.func
def p_plus(p: wp.array4d(dtype=float), w: int, i: int, j: int, k: int) -> wp.vec3:
    return wp.vec3(p[w, wp.min(i + 1, p.shape[1] - 1), j, k], p[w, i, wp.min(j + 1, p.shape[2] - 1), k],
                   p[w, i, j, wp.min(k + 1, p.shape[3] - 1)])


@wp.func
def cell_grad(p: wp.array4d(dtype=float), m: int, w: int, i: int, j: int, k: int, inv_h: wp.vec3) -> wp.vec3:
    """A G p: per axis the mean of the two face gradients (CLOSED faces contribute 0)."""
    fm = fluid_minus(m)
    fp = fluid_plus(m)
    self_w = fm - fp + 2.0 * (open_minus(m) - open_plus(m))
    g = wp.cw_mul(fp, p_plus(p, w, i, j, k)) - wp.cw_mul(fm, p_minus(p, w, i, j, k)) + self_w * p[w, i, j, k]
    return 0.5 * wp.cw_mul(inv_h, g)


@wp.func
def diagonal(m: int, inv_h2: wp.vec3) -> float:
    """Minus the centre weight of L: sum of the FLUID weights 1/h^2 and OPEN weights 2/h^2."""
    return wp.dot(inv_h2, fluid_minus(m) + fluid_plus(m) + 2.0 * (open_minus(m) + open_plus(m)))


@wp.func
def laplacian(p: wp.array4d(dtype=float), m: int, w: int, i: int, j: int, k: int, inv_h2: wp.vec3) -> float:
    """Compact L p = D G p of one cell."""
    nb = wp.cw_mul(fluid_plus(m), p_plus(p, w, i, j, k)) + wp.cw_mul(fluid_minus(m), p_minus(p, w, i, j, k))
    return wp.dot(inv_h2, nb) - diagonal(m, inv_h2) * p[w, i, j, k]


# ----------------------------------------------------------------------------------------------
# set-up (once per reset)
# ----------------------------------------------------------------------------------------------
@wp.kernel
def mark_solid(obstacles: wp.array2d(dtype=wp.vec4), counts: wp.array(dtype=wp.int32), h: wp.vec3,
               solid: wp.array4d(dtype=wp.int32)):
    """solid = 1 where the cell centre lies inside an obstacle sphere."""
    w, i, j, k = wp.tid()
    solid[w, i, j, k] = wp.where(inside_obstacle(obstacles, counts, w, cell_centre(i, j, k, h)) >= 0, 1, 0)


@wp.kernel
def mark_faces(solid: wp.array4d(dtype=wp.int32), mask: wp.array4d(dtype=wp.int32)):
    """Face mask of every cell (module doc): the ground is CLOSED, the other domain faces OPEN."""
    w, i, j, k = wp.tid()
    m = int(0)
    if solid[w, i, j, k] == 0:
        n = wp.vec3i(solid.shape[1], solid.shape[2], solid.shape[3])
        c = wp.vec3i(i, j, k)
        for d in range(6):
            a = d // 2
            q = c
            q[a] = c[a] + 2 * (d % 2) - 1
            if q[a] < 0 or q[a] >= n[a]:
                if a != 2 or q[a] >= 0:
                    m = m | (1 << (OPEN_SHIFT + d))
            elif solid[w, q[0], q[1], q[2]] == 0:
                m = m | (1 << d)
    mask[w, i, j, k] = m


# ----------------------------------------------------------------------------------------------
# one fluid step
# ----------------------------------------------------------------------------------------------
@wp.kernel
def ou_mean_wind(seeds: wp.array(dtype=wp.int32), counter: wp.array(dtype=wp.int32),
                 target: wp.array(dtype=wp.vec3), mean: wp.array(dtype=wp.vec3),
                 decay: wp.vec3, noise: wp.vec3):
    """Exact OU update of each world's mean wind m around target mu, per component:
    m <- mu + (m - mu) e^{-kappa dt} + sigma sqrt((1 - e^{-2 kappa dt}) / (2 kappa)) xi,
    xi ~ N(0, 1) from (seed, step counter) (decay and noise hold the two factors)."""
    w = wp.tid()
    state = wp.rand_init(seeds[w], counter[w])
    counter[w] = counter[w] + 1
    xi = wp.vec3(wp.randn(state), wp.randn(state), wp.randn(state))
    mu = target[w]
    mean[w] = mu + wp.cw_mul(mean[w] - mu, decay) + wp.cw_mul(noise, xi)


@wp.func
def launch_cell(t: int, nx: int, ny: int, nc: int):
    """(w, i, j, c) of thread t of a flat launch over nworld x nx x ny x nc threads,
    t = ((w nx + i) ny + j) nc + c. Called with sizes compiled in as constants (step_kernels,
    sor_kernels), so it costs a few shifts or multiplications, where a 4-D launch divides the 64-bit
    thread index by sizes known only at run time."""
    row = t // nc
    plane = row // ny
    return plane // nx, plane % nx, row % ny, t % nc


@functools.lru_cache(maxsize=None)
def step_kernels(nx: int, ny: int, nz: int, per: int) -> SimpleNamespace:
    """The pointwise kernels of a fluid step on an nx x ny x nz grid, each launched flat over nworld nx ny
    (nz / per) threads (launch_cell), thread (w, i, j, c) handling the `per` cells k = c per .. c per +
    per - 1 along z: a whole column on the CPU, where Warp runs threads serially and per-thread cost
    dominates simple kernels, one cell on a GPU. One Warp module per grid and `per`."""
    nc = nz // per
    module = f"{__name__}.step_{nx}x{ny}x{nz}_{per}"

    @wp.kernel(module=module)
    def advect(u: wp.array4d(dtype=wp.vec3), solid: wp.array4d(dtype=wp.int32), h: wp.vec3, dt: float,
               rk2: int, out: wp.array4d(dtype=wp.vec3)):
        """Semi-Lagrangian advection of Eq. (momentum): out(x) = u(x - dt u*) with the backtrace
        velocity u* = u(x) (Euler, rk2 = 0) or u(x - dt/2 u(x)) (RK2, rk2 = 1); trilinear sampling
        clamped to the grid; 0 in obstacles (native_cells.ADVECT_CELL)."""
        w, i, j, c = launch_cell(wp.tid(), nx, ny, nc)
        for n in range(per):
            advect_cell(u, solid, h, dt, rk2, out, w, i, j, c * per + n, nx, ny, nz)

    @wp.kernel(module=module)
    def diffuse_jacobi(u0: wp.array4d(dtype=wp.vec3), u: wp.array4d(dtype=wp.vec3),
                       solid: wp.array4d(dtype=wp.int32), alpha: wp.vec3, out: wp.array4d(dtype=wp.vec3)):
        """One Jacobi sweep of the implicit viscous step of Eq. (momentum), (I - nu dt lap) u = u0,
        alpha = nu dt / h^2. Neighbours: obstacle cells u = 0 (no slip), domain faces zero gradient,
        the ground mirrors w (no penetration)."""
        w, i, j, c = launch_cell(wp.tid(), nx, ny, nc)
        n3 = wp.vec3i(nx, ny, nz)
        for n in range(per):
            k = c * per + n
            v = wp.vec3(0.0)
            if solid[w, i, j, k] == 0:
                cell = wp.vec3i(i, j, k)
                uc = u[w, i, j, k]
                acc = wp.vec3(0.0)
                for d in range(6):
                    a = d // 2
                    nb_cell = cell
                    nb_cell[a] = cell[a] + 2 * (d % 2) - 1
                    nb = uc
                    if nb_cell[a] < 0 and a == 2:
                        nb = wp.vec3(uc[0], uc[1], -uc[2])
                    elif nb_cell[a] >= 0 and nb_cell[a] < n3[a]:
                        nb = wp.where(solid[w, nb_cell[0], nb_cell[1], nb_cell[2]] != 0, wp.vec3(0.0),
                                      u[w, nb_cell[0], nb_cell[1], nb_cell[2]])
                    acc += alpha[a] * nb
                v = (u0[w, i, j, k] + acc) / (1.0 + 2.0 * (alpha[0] + alpha[1] + alpha[2]))
            out[w, i, j, k] = v

    @wp.kernel(module=module)
    def force(u: wp.array4d(dtype=wp.vec3), mean: wp.array(dtype=wp.vec3), solid: wp.array4d(dtype=wp.int32),
              shear: wp.array(dtype=float), keep: wp.array(dtype=float), relax: float,
              out: wp.array4d(dtype=wp.vec3)):
        """External forcing f of Eq. (momentum), ground drag and obstacle zeroing, fused:
        u <- keep[k] (u + relax (U(z) - u)), U(z) = shear[k] m with shear[k] = (z_k / z_ref)^alpha_s
        (power-law profile times the OU mean vector m), relax = 1 - exp(-dt / T_f), keep[k] the drag
        factor 1 - c (1 - k / n) of the lowest n levels (1 above); u = 0 inside obstacles. out may alias u
        (native_cells.FORCE_CELL)."""
        w, i, j, c = launch_cell(wp.tid(), nx, ny, nc)
        for n in range(per):
            force_cell(u, mean, solid, shear, keep, relax, out, w, i, j, c * per + n, nx, ny, nz)

    @wp.kernel(module=module)
    def divergence(u: wp.array4d(dtype=wp.vec3), mask: wp.array4d(dtype=wp.int32), inv_h: wp.vec3,
                   div: wp.array4d(dtype=float)):
        """b = D u of every cell (0 where the mask is 0), the right-hand side of L p = b
        (native_cells.DIV_CELL)."""
        w, i, j, c = launch_cell(wp.tid(), nx, ny, nc)
        for n in range(per):
            divergence_cell(u, mask, inv_h, div, w, i, j, c * per + n, nx, ny, nz)

    @wp.kernel(module=module)
    def subtract_gradient(u: wp.array4d(dtype=wp.vec3), p: wp.array4d(dtype=float),
                          mask: wp.array4d(dtype=wp.int32), inv_h: wp.vec3, out: wp.array4d(dtype=wp.vec3)):
        """Helmholtz-Hodge correction out = u - A G p (out = u where the mask is 0; out may be u;
        native_cells.GRAD_CELL)."""
        w, i, j, c = launch_cell(wp.tid(), nx, ny, nc)
        for n in range(per):
            subtract_gradient_cell(u, p, mask, inv_h, out, w, i, j, c * per + n, nx, ny, nz)

    @wp.kernel(module=module)
    def advect_force(u: wp.array4d(dtype=wp.vec3), solid: wp.array4d(dtype=wp.int32), h: wp.vec3, dt: float,
                     rk2: int, mean: wp.array(dtype=wp.vec3), shear: wp.array(dtype=float), keep: wp.array(dtype=float),
                     relax: float, out: wp.array4d(dtype=wp.vec3)):
        """advect then force in one pass, out != u (native_cells.advect_force_cell): a fluid step without
        viscosity reads and writes the field once less."""
        w, i, j, c = launch_cell(wp.tid(), nx, ny, nc)
        for n in range(per):
            advect_force_cell(u, solid, h, dt, rk2, mean, shear, keep, relax, out, w, i, j, c * per + n, nx, ny, nz)

    return SimpleNamespace(advect=advect, diffuse_jacobi=diffuse_jacobi, force=force, divergence=divergence,
                           subtract_gradient=subtract_gradient, advect_force=advect_force)


@wp.func
def inverse_diagonal(m: int, inv_h2: wp.vec3) -> float:
    """1 / diagonal(m), 0 where the mask is 0 (cells the SOR never updates)."""
    return wp.where(m == 0, 0.0, 1.0 / diagonal(m, inv_h2))


@wp.kernel
def sor_inverse_diagonal(mask: wp.array4d(dtype=wp.int32), inv_h2: wp.vec3, inv_diag: wp.array4d(dtype=float)):
    """1 / diag per cell (both layouts split it once per reset; the neighbour weights are decoded from
    the mask in each sweep)."""
    w, i, j, k = wp.tid()
    inv_diag[w, i, j, k] = inverse_diagonal(mask[w, i, j, k], inv_h2)


# The colour-split layout of the CPU layout's SOR (projection_cpu._SPLIT): per world a flat row of 6
# parts (p of colour 0 and 1, b of each, 1/diag of each), each part a guard, nx ny nh cells
# (nh = ceil(nz / 2)) and a guard; the face mask likewise in 2 parts. Cell (i, j, k) is of colour
# c = (i + j + k) & 1 and sits in row split_row(j) of its colour's plane i, at k // 2. The GPU layout
# is sor_scratch's.
def split_part(nx: int, ny: int, nz: int) -> int:
    """Entries of one part of the CPU layout's split: a colour's nx ny ceil(nz / 2) cells and two guards."""
    return nx * ny * ((nz + 1) // 2) + 2


@wp.func
def split_row(j: int, ny: int) -> int:
    """The rows of even j first, then those of odd j (projection_cpu._SPLIT's ROW)."""
    return (j & 1) * ((ny + 1) // 2) + (j >> 1)


# The GPU layout's SOR scratch: colour c's cells of row (i, j) are m = 0 .. nh - 1 (k = 2 m + s,
# s = (i + j + c) & 1), in groups of 4, cell m = 4 r + t being entry [t, q] with q = the group's index,
# so that the 4 cells of a thread share one index and consecutive threads read consecutive words.
SOR_GUARD = 32                                  # guard groups at each end of a part: 128-B aligned parts


def sor_groups(nz: int) -> int:
    """Groups of 4 cells in a colour's row of the GPU layout: ceil(ceil(nz / 2) / 4)."""
    return ((nz + 1) // 2 + 3) // 4


def sor_part(nx: int, ny: int, nz: int) -> int:
    """Groups in one part of the GPU layout: a colour's nx ny sor_groups(nz) groups between two guards."""
    return nx * ny * sor_groups(nz) + 2 * SOR_GUARD


def sor_scratch(nworld: int, grid: tuple, device: str) -> tuple:
    """The GPU layout's SOR scratch (sor_kernels), zeroed: per world and cell t of a group, 6 parts
    (p, b and 1/diag of each colour) of sor_part groups, and per group the FLUID bits (0-5) of its 4
    cells in one uint32 (byte t: cell t), in 2 parts alike."""
    part = sor_part(*grid)
    return (wp.zeros((nworld, 4, 6 * part), dtype=float, device=device),
            wp.zeros((nworld, 2 * part), dtype=wp.uint32, device=device))


# One colour's update of the 4 cells m = 4 r + t (k = 2 m + s, s = (i + j + colour) & 1) of group r of
# row (i, j) in the split layout of sor_scratch, as plain C++ (the CPU runs it too): one pointer per
# world and 32-bit offsets, where Warp's indexing spent a 64-bit multiply and a wrap of negative
# indices on each of the 9 indices (docs/ROOFLINE.md section 22).
_SWEEP_GROUP = r"""
const int P = 6 * part;                                     // floats of one cell t's row of parts
float* S = split.data + (long)w * 4 * P;
const int row = (i * ny + j) * nq + r;
const int own = colour * part + SOR_GUARD_GROUPS + row;
const int zq = (1 - colour) * part + SOR_GUARD_GROUPS + row; // the other colour's same row
const int xm = zq - (i > 0 ? ny * nq : 0), xp = zq + (i < nx - 1 ? ny * nq : 0);
const int ym = zq - (j > 0 ? nq : 0), yp = zq + (j < ny - 1 ? nq : 0);
const int s = (i + j + colour) & 1;
const unsigned int bits = fluid.data[(long)w * 2 * part + own];
const float z_end = S[(3 - 3 * s) * P + zq - 1 + 2 * s];  // the group before's last (s = 0), after's first (s = 1)
const float hx = inv_h2[0], hy = inv_h2[1], hz = inv_h2[2];
float d[4], old[4], b[4], x_minus[4], x_plus[4], y_minus[4], y_plus[4], z_row[4];
for (int t = 0; t < 4; ++t) {
  const float* St = S + t * P;
  d[t] = St[4 * part + own]; old[t] = St[own]; b[t] = St[2 * part + own];
  x_minus[t] = St[xm]; x_plus[t] = St[xp]; y_minus[t] = St[ym]; y_plus[t] = St[yp]; z_row[t] = St[zq];
}
#define WEIGHT(F, H) (((cell >> (F)) & 1u) ? (H) : 0.0f)
for (int t = 0; t < 4; ++t) {
  const unsigned int cell = bits >> (8 * t);
  const float z_minus = s == 0 ? (t == 0 ? z_end : z_row[t - 1]) : z_row[t];
  const float z_plus = s == 0 ? z_row[t] : (t == 3 ? z_end : z_row[t + 1]);
  if (d[t] > 0.0f) {
    const float acc = (((((WEIGHT(0, hx) * x_minus[t] + WEIGHT(1, hx) * x_plus[t]) + WEIGHT(2, hy) * y_minus[t])
                         + WEIGHT(3, hy) * y_plus[t]) + WEIGHT(4, hz) * z_minus) + WEIGHT(5, hz) * z_plus);
    S[t * P + own] = old[t] + omega * ((acc - b[t]) * d[t] - old[t]);
  }
}
#undef WEIGHT
""".replace("SOR_GUARD_GROUPS", str(SOR_GUARD))


@wp.func_native(_SWEEP_GROUP)
def sweep_group(split: wp.array3d(dtype=float), fluid: wp.array2d(dtype=wp.uint32), inv_h2: wp.vec3, omega: float,
                colour: int, w: int, i: int, j: int, r: int, nx: int, ny: int, nq: int, part: int):
    """One colour of a red-black SOR sweep of L p = b (Young 1971) in the split layout of sor_scratch
    (arrays contiguous): p <- p + omega ((sum_FLUID p_nb / h^2 - b) / diag - p) for the 4 cells of
    group r of row (i, j). Their +-x and +-y neighbours are the same group of the other colour's
    neighbouring rows (clamped; a clamped one has weight 0), their -z and +z neighbours cells m - 1 + s
    and m + s of the other colour's row: that group and, for the cell at its end, the last cell of the
    group before (s = 0) or the first of the group after (s = 1). The arithmetic of
    projection_cpu._SOLVE, so both layouts give the same fields (a weight-0 neighbour read elsewhere
    can change only the sign of a zero). Reads 1/diag, b, the FLUID bits and the other colour only,
    ~10 B per cell; all loads come before the first store."""
    ...


@wp.func_native(r"""
#if defined(__CUDA_ARCH__) && __CUDA_ARCH__ >= 900
if (clustered) asm volatile("barrier.cluster.arrive.release.aligned;\n\tbarrier.cluster.wait.acquire.aligned;" ::: "memory");
else __syncthreads();
#else
WP_TILE_SYNC();
#endif
""")
def world_sync(clustered: int):
    """Every thread of a world's blocks waits here and then sees the others' stores: a cluster barrier
    (release, acquire) for a cluster of blocks on an sm_90 card, else __syncthreads() for one block; on
    the CPU (wp.config.enable_cpu_blocks, warp_util.init_warp) a block's threads are fibers that take
    turns here."""
    ...


# The block of threads that solves a world on a GPU (sor_kernels' solve), and the blocks of a cluster
# that share a world on an sm_90 card (H100, H200): docs/ROOFLINE.md section 22.
SOR_BLOCK_THREADS = 512
SOR_CLUSTER_BLOCKS = 8


@functools.lru_cache(maxsize=None)
def sor_kernels(nx: int, ny: int, nz: int, block: int, cluster: int) -> SimpleNamespace:
    """The GPU layout's SOR kernels for an nx x ny x nz grid, the sizes compiled in, in the colour-split
    layout of sor_scratch (groups of 4 cells of a colour's row): split_static (once per reset, a flat
    launch, a thread per group of 8 cells of both colours) and solve, a whole solve of each world by a
    cluster of `cluster` blocks of `block` threads, which sweep the world's groups in turn and wait for
    each other after each half-sweep (world_sync). A launch per half-sweep cost ~4 us of ramp-up and
    tail each in a CUDA graph, and kept ~52 launches in a row waiting on each other; a block per world
    was bound by its one SM's instruction rate (docs/ROOFLINE.md section 22). The card runs as many
    worlds at once as clusters fit (WindField's default, 8 blocks of 512 threads: 16-33 on an H100),
    whose split arrays (0.85 MB each) the L2 holds."""
    nq = sor_groups(nz)
    part = sor_part(nx, ny, nz)
    rows = nx * ny * nq                          # groups of a colour (of 8 cells of both colours for the moves)
    module = f"{__name__}.sor_{nx}x{ny}x{nz}_{block}x{cluster}"

    @wp.func
    def group(colour: int, i: int, j: int, r: int) -> int:
        """The index of group r of row (i, j) of a colour: its part, the guard, its plane, its row, r."""
        return colour * part + SOR_GUARD + (i * ny + j) * nq + r

    @wp.kernel(module=module)
    def split_static(mask: wp.array4d(dtype=wp.int32), inv_diag: wp.array4d(dtype=float),
                     split: wp.array3d(dtype=float), fluid: wp.array2d(dtype=wp.uint32)):
        """Once per reset: 1/diag and the FLUID bits of the face mask into the split layout (0 for the
        padding cells k >= nz: never updated)."""
        w, i, j, r = launch_cell(wp.tid(), nx, ny, nq)
        for colour in range(2):
            s = (i + j + colour) & 1
            q = group(colour, i, j, r)
            bits = wp.uint32(0)
            for t in range(4):
                k = 8 * r + 2 * t + s
                if k < nz:
                    split[w, t, 4 * part + q] = inv_diag[w, i, j, k]
                    bits = bits | (wp.uint32(mask[w, i, j, k] & 63) << wp.uint32(8 * t))
            fluid[w, q] = bits

    @wp.func
    def row_of(g: int):
        """(i, j, r) of group g = (i ny + j) nq + r of a colour."""
        return g // (ny * nq), (g // nq) % ny, g % nq

    @wp.func
    def move(p: wp.array4d(dtype=float), b: wp.array4d(dtype=float), split: wp.array3d(dtype=float),
             inward: int, w: int, g: int):
        """The 8 cells k = 8 r .. 8 r + 7 of row (i, j) of group g (row_of): at the start of a solve
        (inward = 1) p and b into the split layout; at its end (inward = 0) p back from it."""
        i, j, r = row_of(g)
        for colour in range(2):
            s = (i + j + colour) & 1
            q = group(colour, i, j, r)
            for t in range(4):
                k = 8 * r + 2 * t + s
                if k < nz:
                    if inward != 0:
                        split[w, t, q] = p[w, i, j, k]
                        split[w, t, 2 * part + q] = b[w, i, j, k]
                    else:
                        p[w, i, j, k] = split[w, t, q]

    threads = block * cluster                    # a world's threads
    clustered = int(cluster > 1)

    @wp.kernel(module=module, launch_bounds=block, cluster_dim=cluster)
    def solve(p: wp.array4d(dtype=float), b: wp.array4d(dtype=float), split: wp.array3d(dtype=float),
              fluid: wp.array2d(dtype=wp.uint32), inv_h2: wp.vec3, omega: float, iterations: int):
        """`iterations` red-black SOR sweeps of every world's L p = b from the p it holds (Young 1971),
        launched over nworld x block x cluster threads with block_dim = block: cluster w solves world w.
        Its threads move p and b into the split layout, take the groups of each colour in turn (g =
        lane, lane + threads, ...; sweep_group), wait for each other after each half-sweep, then move p
        back."""
        t = wp.tid()
        w = t // threads
        lane = t % threads
        for g in range(lane, rows, threads):
            move(p, b, split, 1, w, g)
        world_sync(clustered)
        for _ in range(iterations):
            for colour in range(2):
                for g in range(lane, rows, threads):
                    i, j, r = row_of(g)
                    sweep_group(split, fluid, inv_h2, omega, colour, w, i, j, r, nx, ny, nq, part)
                world_sync(clustered)
        for g in range(lane, rows, threads):
            move(p, b, split, 0, w, g)

    return SimpleNamespace(split_static=split_static, solve=solve, threads=threads, block=block, cluster=cluster)


# ----------------------------------------------------------------------------------------------
# diagnostics
# ----------------------------------------------------------------------------------------------
@wp.kernel
def poisson_residual(p: wp.array4d(dtype=float), b: wp.array4d(dtype=float), mask: wp.array4d(dtype=wp.int32),
                     solid: wp.array4d(dtype=wp.int32), inv_h2: wp.vec3,
                     sum_sq: wp.array(dtype=float), fluid_cells: wp.array(dtype=float)):
    """Per world: sum over fluid cells of (b - L p)^2, and the number of fluid cells."""
    w, i, j, k = wp.tid()
    if solid[w, i, j, k] != 0:
        return
    m = mask[w, i, j, k]
    r = b[w, i, j, k] - laplacian(p, m, w, i, j, k, inv_h2)
    wp.atomic_add(sum_sq, w, r * r)
    wp.atomic_add(fluid_cells, w, 1.0)


@wp.func
def rc_velocity(u: wp.array4d(dtype=wp.vec3), p: wp.array4d(dtype=float), mask: wp.array4d(dtype=wp.int32),
                w: int, i: int, j: int, k: int, inv_h: wp.vec3) -> wp.vec3:
    """u + A G p: the cell velocity before its pressure correction."""
    return u[w, i, j, k] + cell_grad(p, mask[w, i, j, k], w, i, j, k, inv_h)


@wp.kernel
def divergence_rhie_chow(u: wp.array4d(dtype=wp.vec3), p: wp.array4d(dtype=float),
                         mask: wp.array4d(dtype=wp.int32), inv_h: wp.vec3, div: wp.array4d(dtype=float)):
    """Divergence of the Rhie-Chow face fluxes: D mean(u + A G p) - L p (0 where the mask is 0)."""
    w, i, j, k = wp.tid()
    m = mask[w, i, j, k]
    if m == 0:
        div[w, i, j, k] = 0.0
        return
    nx = u.shape[1] - 1
    ny = u.shape[2] - 1
    nz = u.shape[3] - 1
    vc = rc_velocity(u, p, mask, w, i, j, k, inv_h)
    vp = wp.vec3(rc_velocity(u, p, mask, w, wp.min(i + 1, nx), j, k, inv_h)[0],
                 rc_velocity(u, p, mask, w, i, wp.min(j + 1, ny), k, inv_h)[1],
                 rc_velocity(u, p, mask, w, i, j, wp.min(k + 1, nz), inv_h)[2])
    vm = wp.vec3(rc_velocity(u, p, mask, w, wp.max(i - 1, 0), j, k, inv_h)[0],
                 rc_velocity(u, p, mask, w, i, wp.max(j - 1, 0), k, inv_h)[1],
                 rc_velocity(u, p, mask, w, i, j, wp.max(k - 1, 0), inv_h)[2])
    fp = wp.cw_mul(fluid_plus(m), 0.5 * (vc + vp)) + wp.cw_mul(open_plus(m), vc)
    fm = wp.cw_mul(fluid_minus(m), 0.5 * (vc + vm)) + wp.cw_mul(open_minus(m), vc)
    inv_h2 = wp.cw_mul(inv_h, inv_h)
    div[w, i, j, k] = wp.dot(fp - fm, inv_h) - laplacian(p, m, w, i, j, k, inv_h2)
