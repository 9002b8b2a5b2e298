"""The smallest eigenvalues of symmetric 3x3 matrices by the Jacobi kernel (planning/sym3.py) against
LAPACK's (numpy.linalg.eigvalsh), to float64 round-off of the matrix's norm."""
import numpy as np
import pytest
import torch
import warp as wp

from gsl_mujoco.planning.sym3 import smallest_eigenvalues
from gsl_mujoco.warp_util import init_warp

init_warp()


def _relative_error(m: np.ndarray) -> float:
    got = smallest_eigenvalues(torch.as_tensor(m)).numpy()
    lam = np.linalg.eigvalsh(m)
    return float(np.max(np.abs(got - lam[:, 0]) / np.abs(lam).max(axis=1)))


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
    np.testing.assert_array_equal(smallest_eigenvalues(torch.as_tensor(exact)).numpy(), [3.0, 1.0, -2.0])


def test_batch_shapes_and_bad_input():
    a = torch.as_tensor(np.tile(np.diag([2.0, 3.0, 4.0]), (2, 5, 1, 1)))
    assert smallest_eigenvalues(a).shape == (2, 5)
    assert smallest_eigenvalues(torch.zeros((0, 3, 3), dtype=torch.float64)).shape == (0,)
    with pytest.raises(ValueError, match=r"a has shape \(4, 2, 2\); expected \(\.\.\., 3, 3\)"):
        smallest_eigenvalues(torch.zeros((4, 2, 2)))


@pytest.mark.skipif(not wp.is_cuda_available(), reason="no CUDA device")
def test_cuda_gives_the_cpu_eigenvalues():
    rng = np.random.default_rng(2)
    x = torch.as_tensor(rng.normal(size=(3000, 3, 3)))
    m = x + x.transpose(1, 2)
    np.testing.assert_allclose(smallest_eigenvalues(m.cuda()).cpu().numpy(), smallest_eigenvalues(m).numpy(),
                               rtol=0, atol=1e-13 * float(m.abs().max()))
