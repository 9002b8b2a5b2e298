"""The smallest eigenvalue of a symmetric 3x3 matrix as a Warp function, in a thread's registers.

The EMGR planner of Eq. (planner_phi) needs sigma_min of one Gramian per candidate and drone (~26 per
drone every step; emgr_device.choose calls this for each). torch.linalg.eigvalsh hands such batches
to cuSOLVER's batched Jacobi solver or to a loop over single solves, whose cost and launches depend on
the torch build (several are known to be slow for small batched matrices); here each thread runs the
cyclic Jacobi method (Golub & Van Loan, Matrix Computations, Sec. 8.5) in float64 registers. Jacobi
is backward stable: the eigenvalues come within a few ulps of |A| of the exact ones, as LAPACK's do.
"""
from __future__ import annotations

import warp as wp

__all__ = ["smallest_eigenvalue"]

# Cyclic sweeps over the three off-diagonal pairs. Convergence is quadratic: on random and
# rank-deficient test matrices 4 sweeps reach float64 round-off (tests/test_sym3.py); 6 leave room.
SWEEPS = 6
NEGLIGIBLE = wp.constant(wp.float64(1e-18))

wp.set_module_options({"enable_backward": False})


@wp.func
def _rotate(a: wp.mat33d, p: int, q: int, r: int) -> wp.mat33d:
    """A with its (p, q) entry zeroed by the Jacobi rotation of the smaller angle, t = tan(angle) =
    sgn(theta) / (|theta| + sqrt(theta^2 + 1)), theta = (a_qq - a_pp) / (2 a_pq); r is the third index.
    Only rows and columns p and q change: a_pp - t a_pq, a_qq + t a_pq, and (a_rp, a_rq) turned by
    the angle. An entry below NEGLIGIBLE of its diagonal pair is left (it moves the eigenvalues by
    its square over their gap: nothing in float64)."""
    m = wp.mat33d(a)
    apq = m[p, q]
    if wp.abs(apq) > NEGLIGIBLE * (wp.abs(m[p, p]) + wp.abs(m[q, q])):
        theta = (m[q, q] - m[p, p]) / (wp.float64(2.0) * apq)
        t = wp.float64(1.0) / (wp.abs(theta) + wp.sqrt(theta * theta + wp.float64(1.0)))
        if theta < wp.float64(0.0):
            t = -t
        c = wp.float64(1.0) / wp.sqrt(t * t + wp.float64(1.0))
        s = t * c
        arp = m[r, p]
        arq = m[r, q]
        m[p, p] = m[p, p] - t * apq
        m[q, q] = m[q, q] + t * apq
        m[p, q] = wp.float64(0.0)
        m[q, p] = wp.float64(0.0)
        m[r, p] = c * arp - s * arq
        m[p, r] = m[r, p]
        m[r, q] = s * arp + c * arq
        m[q, r] = m[r, q]
    return m


@wp.func
def smallest_eigenvalue(a: wp.mat33d) -> wp.float64:
    """The smallest eigenvalue of the symmetric matrix a, by SWEEPS cyclic Jacobi sweeps."""
    m = wp.float64(0.5) * (a + wp.transpose(a))          # symmetric to round-off, as eigvalsh assumes
    for _ in range(SWEEPS):
        m = _rotate(m, 0, 1, 2)
        m = _rotate(m, 0, 2, 1)
        m = _rotate(m, 1, 2, 0)
    return wp.min(wp.min(m[0, 0], m[1, 1]), m[2, 2])
