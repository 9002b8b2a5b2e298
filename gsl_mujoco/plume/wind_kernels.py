"""Warp kernels of the stable-fluids wind solver (paper Sec. II-A); the class lives in wind.py.

Discretisation (collocated, cell-centred grid of grid.py). Every cell face is one of three kinds:

* FLUID  - between two fluid cells: face velocity = mean of the two cell velocities, pressure
  gradient (p_b - p_a) / h.
* CLOSED - touching an obstacle cell or the ground z = 0: zero normal flux (u = 0 in obstacles,
  w = 0 at the ground) and zero pressure gradient (homogeneous Neumann, dp/dn = 0).
* OPEN   - the 4 lateral faces and the sky: free outflow, face velocity = the boundary cell's value
  (zero gradient) and Dirichlet p = 0 on the face itself (ghost pressure -p).

Divergence D, face gradient G and the compact 7-point Laplacian L = D G are built from these faces
(finite volumes). The cell-centred velocity is corrected with the mean of its two face gradients
(Rhie-Chow / approximate projection), and "divergence" means the divergence of the Rhie-Chow face
fluxes F = mean(u) + mean(A G p) - G p, which after a solve equals the Poisson residual b - L p.
Each cell stores a 12-bit mask of its six face kinds (2 bits per face), built once per reset.
"""
from __future__ import annotations

import warp as wp

from .grid import inside_obstacle, sample_vec3

FACE_FLUID = wp.constant(0)
FACE_CLOSED = wp.constant(1)
FACE_OPEN = wp.constant(2)


# ----------------------------------------------------------------------------------------------
# helpers
# ----------------------------------------------------------------------------------------------
@wp.func
def face_kind(flags: int, d: int) -> int:
    """Kind of face d (0:-x 1:+x 2:-y 3:+y 4:-z 5:+z) from a cell's mask."""
    return (flags >> (2 * d)) & 3


@wp.func
def cell_centre(i: int, j: int, k: int, h: wp.vec3) -> wp.vec3:
    return wp.vec3((float(i) + 0.5) * h[0], (float(j) + 0.5) * h[1], (float(k) + 0.5) * h[2])


@wp.func
def face_grad(p: wp.array4d(dtype=float), flags: int, w: int, i: int, j: int, k: int,
              d: int, inv_h: float) -> float:
    """Pressure gradient on face d of cell (i,j,k), oriented along +axis (G in the module doc)."""
    kind = face_kind(flags, d)
    if kind == FACE_CLOSED:
        return 0.0
    pc = p[w, i, j, k]
    pn = -pc                                 # OPEN: ghost of p = 0 on the face
    if kind == FACE_FLUID:
        a = d // 2
        s = 2 * (d % 2) - 1
        if a == 0:
            pn = p[w, i + s, j, k]
        elif a == 1:
            pn = p[w, i, j + s, k]
        else:
            pn = p[w, i, j, k + s]
    if d % 2 == 1:
        return (pn - pc) * inv_h
    return (pc - pn) * inv_h


@wp.func
def face_vel(u: wp.array4d(dtype=wp.vec3), flags: int, w: int, i: int, j: int, k: int,
             d: int) -> float:
    """Normal velocity on face d of cell (i,j,k) from the cell velocities (mean, 0 or outflow)."""
    kind = face_kind(flags, d)
    a = d // 2
    if kind == FACE_CLOSED:
        return 0.0
    uc = u[w, i, j, k][a]
    if kind == FACE_OPEN:
        return uc
    s = 2 * (d % 2) - 1
    if a == 0:
        return 0.5 * (uc + u[w, i + s, j, k][a])
    if a == 1:
        return 0.5 * (uc + u[w, i, j + s, k][a])
    return 0.5 * (uc + u[w, i, j, k + s][a])


@wp.func
def cell_grad(p: wp.array4d(dtype=float), flags: int, w: int, i: int, j: int, k: int,
              inv_h: wp.vec3) -> wp.vec3:
    """Cell pressure gradient: mean of the two face gradients per axis (A G p)."""
    gx = 0.5 * (face_grad(p, flags, w, i, j, k, 0, inv_h[0]) + face_grad(p, flags, w, i, j, k, 1, inv_h[0]))
    gy = 0.5 * (face_grad(p, flags, w, i, j, k, 2, inv_h[1]) + face_grad(p, flags, w, i, j, k, 3, inv_h[1]))
    gz = 0.5 * (face_grad(p, flags, w, i, j, k, 4, inv_h[2]) + face_grad(p, flags, w, i, j, k, 5, inv_h[2]))
    return wp.vec3(gx, gy, gz)


@wp.func
def laplacian(p: wp.array4d(dtype=float), flags: int, w: int, i: int, j: int, k: int,
              inv_h: wp.vec3) -> float:
    """Compact L p = D G p of one fluid cell."""
    lap = float(0.0)
    for a in range(3):
        lap += (face_grad(p, flags, w, i, j, k, 2 * a + 1, inv_h[a])
                - face_grad(p, flags, w, i, j, k, 2 * a, inv_h[a])) * inv_h[a]
    return lap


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
def mark_faces(solid: wp.array4d(dtype=wp.int32), flags: wp.array4d(dtype=wp.int32)):
    """Face-kind mask of every fluid cell (see the module doc); 0 in obstacle cells (unused)."""
    w, i, j, k = wp.tid()
    if solid[w, i, j, k] != 0:
        flags[w, i, j, k] = 0
        return
    n = wp.vec3i(solid.shape[1], solid.shape[2], solid.shape[3])
    c = wp.vec3i(i, j, k)
    m = int(0)
    for d in range(6):
        a = d // 2
        q = c
        q[a] = c[a] + 2 * (d % 2) - 1
        kind = FACE_FLUID
        if q[a] < 0 or q[a] >= n[a]:
            kind = wp.where(a == 2 and q[a] < 0, FACE_CLOSED, FACE_OPEN)   # ground is a wall
        elif solid[w, q[0], q[1], q[2]] != 0:
            kind = FACE_CLOSED
        m = m | (kind << (2 * d))
    flags[w, i, j, k] = m


# ----------------------------------------------------------------------------------------------
# one fluid step
# ----------------------------------------------------------------------------------------------
@wp.kernel
def ou_mean_wind(seeds: wp.array(dtype=wp.int32), counter: wp.array(dtype=wp.int32),
                 target: wp.array(dtype=wp.vec3), mean: wp.array(dtype=wp.vec3),
                 decay: wp.vec3, noise: wp.vec3):
    """Exact OU update of each world's mean wind m around target mu, per component:
    m <- mu + (m - mu) e^{-kappa dt} + sigma sqrt((1 - e^{-2 kappa dt}) / (2 kappa)) xi
    (decay and noise hold those two factors). The device counter makes the stream reproducible."""
    w = wp.tid()
    state = wp.rand_init(seeds[w], counter[w])
    counter[w] = counter[w] + 1
    xi = wp.vec3(wp.randn(state), wp.randn(state), wp.randn(state))
    mu = target[w]
    m = mean[w]
    mean[w] = mu + wp.cw_mul(m - mu, decay) + wp.cw_mul(noise, xi)


@wp.kernel
def advect(u: wp.array4d(dtype=wp.vec3), solid: wp.array4d(dtype=wp.int32), h: wp.vec3, dt: float,
           out: wp.array4d(dtype=wp.vec3)):
    """Semi-Lagrangian advection (Stable Fluids): RK2 backtrace, trilinear sample of u at the foot."""
    w, i, j, k = wp.tid()
    if solid[w, i, j, k] != 0:
        out[w, i, j, k] = wp.vec3(0.0)
        return
    x = cell_centre(i, j, k, h)
    mid = x - 0.5 * dt * u[w, i, j, k]
    foot = x - dt * sample_vec3(u, w, mid, h)
    out[w, i, j, k] = sample_vec3(u, w, foot, h)


@wp.kernel
def diffuse_jacobi(u0: wp.array4d(dtype=wp.vec3), u: wp.array4d(dtype=wp.vec3),
                   solid: wp.array4d(dtype=wp.int32), alpha: wp.vec3,
                   out: wp.array4d(dtype=wp.vec3)):
    """One Jacobi sweep of implicit viscosity (I - nu dt lap) u = u0, alpha = nu dt / h^2.
    Neighbours: obstacle cells give u = 0 (no slip), open faces zero gradient, the ground mirrors w."""
    w, i, j, k = wp.tid()
    if solid[w, i, j, k] != 0:
        out[w, i, j, k] = wp.vec3(0.0)
        return
    n = wp.vec3i(u.shape[1], u.shape[2], u.shape[3])
    c = wp.vec3i(i, j, k)
    uc = u[w, i, j, k]
    acc = wp.vec3(0.0)
    diag = float(1.0)
    for d in range(6):
        a = d // 2
        q = c
        q[a] = c[a] + 2 * (d % 2) - 1
        nb = uc
        if q[a] < 0 and a == 2:
            nb = wp.vec3(uc[0], uc[1], -uc[2])
        elif q[a] >= 0 and q[a] < n[a]:
            if solid[w, q[0], q[1], q[2]] != 0:
                nb = wp.vec3(0.0)
            else:
                nb = u[w, q[0], q[1], q[2]]
        acc += alpha[a] * nb
        diag += alpha[a]
    out[w, i, j, k] = (u0[w, i, j, k] + acc) / diag


@wp.kernel
def force(u: wp.array4d(dtype=wp.vec3), mean: wp.array(dtype=wp.vec3),
          solid: wp.array4d(dtype=wp.int32), h: wp.vec3, z_ref: float, alpha_s: float,
          relax: float, drag: float, drag_cells: int, out: wp.array4d(dtype=wp.vec3)):
    """External forcing f, ground drag and obstacle zeroing, fused.

    u <- u + relax (U(z) - u), U(z) = (z / z_ref)^alpha_s m (power-law shear times the OU mean
    vector m), relax = 1 - exp(-dt / T_f); then u *= 1 - c (1 - k / n) in the lowest n cells
    (k = 0 at the ground); u = 0 inside obstacles. out may alias u."""
    w, i, j, k = wp.tid()
    if solid[w, i, j, k] != 0:
        out[w, i, j, k] = wp.vec3(0.0)
        return
    z = (float(k) + 0.5) * h[2]
    target = wp.pow(z / z_ref, alpha_s) * mean[w]
    v = u[w, i, j, k]
    v = v + relax * (target - v)
    if k < drag_cells:
        v = v * (1.0 - drag * (1.0 - float(k) / float(drag_cells)))
    out[w, i, j, k] = v


@wp.kernel
def divergence_plain(u: wp.array4d(dtype=wp.vec3), flags: wp.array4d(dtype=wp.int32),
                     solid: wp.array4d(dtype=wp.int32), inv_h: wp.vec3, div: wp.array4d(dtype=float)):
    """b = D u: net outflow of the face velocities of each fluid cell per volume (0 in obstacles)."""
    w, i, j, k = wp.tid()
    if solid[w, i, j, k] != 0:
        div[w, i, j, k] = 0.0
        return
    f = flags[w, i, j, k]
    b = float(0.0)
    for a in range(3):
        b += (face_vel(u, f, w, i, j, k, 2 * a + 1) - face_vel(u, f, w, i, j, k, 2 * a)) * inv_h[a]
    div[w, i, j, k] = b


@wp.kernel
def sor_sweep(p: wp.array4d(dtype=float), b: wp.array4d(dtype=float), flags: wp.array4d(dtype=wp.int32),
              solid: wp.array4d(dtype=wp.int32), inv_h2: wp.vec3, omega: float, colour: int):
    """One colour of a red-black SOR sweep on L p = b (cells with (i+j+k) % 2 == colour).

    Launched over (nworld, nx, ny, ceil(nz/2)): thread kk updates k = 2 kk + ((i+j+colour) & 1)."""
    w, i, j, kk = wp.tid()
    k = 2 * kk + ((i + j + colour) & 1)
    if k >= p.shape[3]:
        return
    if solid[w, i, j, k] != 0:
        return
    f = flags[w, i, j, k]
    acc = float(0.0)
    diag = float(0.0)
    for d in range(6):
        kind = face_kind(f, d)
        a = d // 2
        if kind == FACE_FLUID:
            s = 2 * (d % 2) - 1
            pn = float(0.0)
            if a == 0:
                pn = p[w, i + s, j, k]
            elif a == 1:
                pn = p[w, i, j + s, k]
            else:
                pn = p[w, i, j, k + s]
            acc += inv_h2[a] * pn
            diag += inv_h2[a]
        elif kind == FACE_OPEN:
            diag += 2.0 * inv_h2[a]
    if diag > 0.0:
        pc = p[w, i, j, k]
        p[w, i, j, k] = pc + omega * ((acc - b[w, i, j, k]) / diag - pc)


@wp.kernel
def subtract_gradient(u: wp.array4d(dtype=wp.vec3), p: wp.array4d(dtype=float),
                      flags: wp.array4d(dtype=wp.int32), solid: wp.array4d(dtype=wp.int32),
                      inv_h: wp.vec3):
    """u <- u - A G p (Helmholtz-Hodge correction of the cell velocities)."""
    w, i, j, k = wp.tid()
    if solid[w, i, j, k] != 0:
        return
    u[w, i, j, k] = u[w, i, j, k] - cell_grad(p, flags[w, i, j, k], w, i, j, k, inv_h)


@wp.kernel
def poisson_residual(p: wp.array4d(dtype=float), b: wp.array4d(dtype=float),
                     flags: wp.array4d(dtype=wp.int32), solid: wp.array4d(dtype=wp.int32),
                     inv_h: wp.vec3, sum_sq: wp.array(dtype=float), fluid_cells: wp.array(dtype=float)):
    """Per world: sum of (b - L p)^2 and number of fluid cells (diagnostic)."""
    w, i, j, k = wp.tid()
    if solid[w, i, j, k] != 0:
        return
    r = b[w, i, j, k] - laplacian(p, flags[w, i, j, k], w, i, j, k, inv_h)
    wp.atomic_add(sum_sq, w, r * r)
    wp.atomic_add(fluid_cells, w, 1.0)


@wp.kernel
def divergence_rhie_chow(u: wp.array4d(dtype=wp.vec3), p: wp.array4d(dtype=float),
                         flags: wp.array4d(dtype=wp.int32), solid: wp.array4d(dtype=wp.int32),
                         inv_h: wp.vec3, div: wp.array4d(dtype=float)):
    """Divergence of the Rhie-Chow face fluxes F = mean(u + A G p) - G p (0 in obstacles)."""
    w, i, j, k = wp.tid()
    if solid[w, i, j, k] != 0:
        div[w, i, j, k] = 0.0
        return
    f = flags[w, i, j, k]
    b = float(0.0)
    for a in range(3):
        b += (face_vel(u, f, w, i, j, k, 2 * a + 1) - face_vel(u, f, w, i, j, k, 2 * a)) * inv_h[a]
    # the pressure part: D mean(A G p) - D G p
    g = cell_grad(p, f, w, i, j, k, inv_h)
    c = wp.vec3i(i, j, k)
    for d in range(6):
        a = d // 2
        s = 2 * (d % 2) - 1
        kind = face_kind(f, d)
        ga = float(0.0)
        if kind == FACE_OPEN:
            ga = g[a]
        elif kind == FACE_FLUID:
            q = c
            q[a] = c[a] + s
            gq = cell_grad(p, flags[w, q[0], q[1], q[2]], w, q[0], q[1], q[2], inv_h)
            ga = 0.5 * (g[a] + gq[a])
        b += float(s) * ga * inv_h[a]
    b -= laplacian(p, f, w, i, j, k, inv_h)
    div[w, i, j, k] = b
