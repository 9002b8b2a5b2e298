"""The smallest eigenvalue of symmetric 3x3 matrices by the Jacobi function (planning/sym3.py) against
LAPACK's (numpy.linalg.eigvalsh), to float64 round-off of the matrix's norm."""
import numpy as np
import pytest
import warp as wp

from gsl_mujoco.planning.sym3 import smallest_eigenvalue
from gsl_mujoco.warp_util import init_warp

init_warp()


@wp.kernel
def _each(a: wp.array(dtype=wp.mat33d), out: wp.array(dtype=wp.float64)):
    i = wp.tid()
    out[i] = smallest_eigenvalue(a[i])


def smallest(m: np.ndarray, device: str = "cpu") -> np.ndarray:
    """smallest_eigenvalue of each matrix of m (n, 3, 3), a thread each on `device`."""
    out = wp.zeros(len(m), dtype=wp.float64, device=device)
    wp.launch(_each, dim=len(m), inputs=[wp.array(m, dtype=wp.mat33d, device=device)], outputs=[out], device=device)
    return out.numpy()


def _relative_error(m: np.ndarray) -> float:
    lam = np.linalg.eigvalsh(m)
    return float(np.max(np.abs(smallest(m) - lam[:, 0]) / np.abs(lam).max(axis=1)))


def test_random_symmetric_matrices_of_any_scale_and_sign():
    rng = np.random.default_rng(0)
    x = rng.normal(size=(4000, 3, 3))
    m = (x + np.swapaxes(x, 1, 2)) * 10.0 ** rng.uniform(-20, 5, size=(4000, 1, 1))
    assert _relative_error(m) < 1e-14


def test_rank_deficient_and_repeated_eigenvalues():
    """Rank 1 (the planner's psi psi^T without a Gramian) and rank 2 give 0 to round-off; a repeated
    or a diagonal spectrum comes out exactly."""
    rng = np.random.default_rng(1)
    psi = rng.normal(size=(500, 3))
    y = rng.normal(size=(500, 3, 2))
    assert _relative_error(psi[:, :, None] * psi[:, None, :] * 1e-10) < 1e-14
    assert _relative_error(y @ np.swapaxes(y, 1, 2)) < 1e-14
    exact = np.array([3.0 * np.eye(3), np.diag([1.0, 1.0, 5.0]), np.diag([7.0, -2.0, 4.0])])
    np.testing.assert_array_equal(smallest(exact), [3.0, 1.0, -2.0])


@pytest.mark.skipif(not wp.is_cuda_available(), reason="no CUDA device")
def test_cuda_gives_the_cpu_eigenvalues():
    rng = np.random.default_rng(2)
    x = rng.normal(size=(3000, 3, 3))
    m = x + np.swapaxes(x, 1, 2)
    np.testing.assert_allclose(smallest(m, "cuda"), smallest(m), rtol=0, atol=1e-13 * float(np.abs(m).max()))
