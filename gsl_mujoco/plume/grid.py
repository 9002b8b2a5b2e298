"""The collocated wind grid (paper II-A) and the Warp functions every plume kernel shares.

Cell (i, j, k) holds the value at its centre ((i+0.5) dx, (j+0.5) dy, (k+0.5) dz). Fields carry a
leading world axis: a vector field is ``wp.array4d(dtype=wp.vec3)`` of shape (nworld, nx, ny, nz).
Obstacles are spheres stored as ``wp.array2d(dtype=wp.vec4)`` of shape (nworld, max_obstacles),
rows (cx, cy, cz, radius), with ``wp.array(dtype=wp.int32)`` counts per world.
"""
from __future__ import annotations

import warp as wp


@wp.func
def cell_coord(p: wp.vec3, h: wp.vec3) -> wp.vec3:
    """Continuous cell-centre coordinate of a point: 0 at the first cell centre."""
    return wp.vec3(p[0] / h[0] - 0.5, p[1] / h[1] - 0.5, p[2] / h[2] - 0.5)


@wp.func
def sample_vec3(field: wp.array4d(dtype=wp.vec3), world: int, p: wp.vec3, h: wp.vec3) -> wp.vec3:
    """Trilinear interpolation of a cell-centred vector field at point p (clamped to the grid)."""
    nx = field.shape[1]
    ny = field.shape[2]
    nz = field.shape[3]
    c = cell_coord(p, h)
    x = wp.clamp(c[0], 0.0, float(nx - 1))
    y = wp.clamp(c[1], 0.0, float(ny - 1))
    z = wp.clamp(c[2], 0.0, float(nz - 1))
    i0 = wp.min(int(wp.floor(x)), nx - 2)
    j0 = wp.min(int(wp.floor(y)), ny - 2)
    k0 = wp.min(int(wp.floor(z)), nz - 2)
    fx = x - float(i0)
    fy = y - float(j0)
    fz = z - float(k0)
    c00 = wp.lerp(field[world, i0, j0, k0], field[world, i0 + 1, j0, k0], fx)
    c10 = wp.lerp(field[world, i0, j0 + 1, k0], field[world, i0 + 1, j0 + 1, k0], fx)
    c01 = wp.lerp(field[world, i0, j0, k0 + 1], field[world, i0 + 1, j0, k0 + 1], fx)
    c11 = wp.lerp(field[world, i0, j0 + 1, k0 + 1], field[world, i0 + 1, j0 + 1, k0 + 1], fx)
    return wp.lerp(wp.lerp(c00, c10, fy), wp.lerp(c01, c11, fy), fz)


@wp.func
def inside_obstacle(obstacles: wp.array2d(dtype=wp.vec4), counts: wp.array(dtype=wp.int32),
                    world: int, p: wp.vec3) -> int:
    """Index of the first obstacle sphere containing p, or -1."""
    for o in range(counts[world]):
        s = obstacles[world, o]
        if wp.length(p - wp.vec3(s[0], s[1], s[2])) < s[3]:
            return o
    return -1
