"""warp_launch.launch: a replayed launch computes what wp.launch computes with the same arguments,
whatever changed between calls, and refuses arguments that wp.launch would refuse."""
import numpy as np
import pytest
import torch
import warp as wp

from gsl_mujoco.warp_launch import launch
from gsl_mujoco.warp_util import init_warp

init_warp()
CUDA = pytest.mark.skipif(not wp.is_cuda_available(), reason="no CUDA device")
DEVICES = pytest.mark.parametrize("device", ["cpu", pytest.param("cuda:0", marks=CUDA)])


@wp.kernel
def _affine(points: wp.array2d(dtype=wp.vec3d), rows: wp.array(dtype=wp.int64), scale: wp.float64, shift: int,
            out: wp.array2d(dtype=wp.float64)):
    i, j = wp.tid()
    p = points[rows[i], j]
    out[i, j] = scale * (p[0] + wp.float64(2.0) * p[1] + wp.float64(3.0) * p[2]) + wp.float64(shift)


@wp.kernel
def _lane_sums(x: wp.array2d(dtype=wp.float64), out: wp.array(dtype=wp.float64)):
    i, lane = wp.tid()
    s = wp.float64(0.0)
    for j in range(lane, x.shape[1], wp.block_dim()):
        s += x[i, j]
    total = wp.tile_sum(wp.tile(s))
    if lane == 0:
        out[i] = total[0]


def _reference(points, rows, scale, shift, cols):
    p = points[rows][:, :cols]
    return scale * (p[..., 0] + 2.0 * p[..., 1] + 3.0 * p[..., 2]) + shift


@DEVICES
def test_replays_follow_every_change_of_arguments_and_dimensions(device):
    rng = np.random.default_rng(0)
    points = torch.from_numpy(rng.normal(size=(6, 5, 3))).to(device)
    out = torch.zeros((6, 5), dtype=torch.float64, device=device)
    calls = [(np.array([0, 1, 2, 3]), 1.5, 0, 5), (np.array([5, 4]), 1.5, 0, 5),       # new rows, same scalars
             (np.array([5, 4]), -2.0, 7, 5), (np.array([1, 1, 3]), -2.0, 7, 2),         # new scalars, fewer columns
             (np.array([2, 0, 1, 3, 4, 5]), 0.25, -3, 4)]
    for rows, scale, shift, cols in calls:
        out.zero_()
        launch(_affine, (len(rows), cols), [points, torch.from_numpy(rows).to(device), scale, shift, out], device)
        host = out.cpu().numpy()
        np.testing.assert_allclose(host[:len(rows), :cols], _reference(points.cpu().numpy(), rows, scale, shift, cols),
                                   rtol=1e-15, atol=1e-15)
        assert not host[len(rows):].any() and not host[:, cols:].any()     # nothing outside the launch's threads
    rows = torch.arange(6, device=device)
    for change in (lambda: points.mul_(2.0),                                # the same tensor, new values
                   lambda: points.set_(points.flip(0).contiguous()),        # ... moved to new memory
                   lambda: points.transpose_(0, 1).transpose_(0, 1)[:3]):   # ... where it was: nothing
        change()
        launch(_affine, (6, 5), [points, rows, 1.0, 1, out], device)
        np.testing.assert_allclose(out.cpu().numpy(), _reference(points.cpu().numpy(), np.arange(6), 1.0, 1, 5),
                                   rtol=1e-15, atol=1e-15)


def test_strided_views_numpy_arrays_and_warp_arrays_are_read_where_they_lie():
    rng = np.random.default_rng(1)
    base = torch.from_numpy(rng.normal(size=(4, 10, 3)))
    view = base[:, ::2]                                                    # every other point: strided rows
    rows = np.arange(4, dtype=np.int64)
    out = np.zeros((4, 5))
    launch(_affine, (4, 5), [view, rows, 1.0, 0, out], "cpu")
    np.testing.assert_array_equal(out, _reference(view.numpy(), rows, 1.0, 0, 5))
    as_warp = wp.array(np.ascontiguousarray(view.numpy()), dtype=wp.vec3d, device="cpu")
    launch(_affine, (4, 5), [as_warp, rows, 2.0, 0, out], "cpu")
    np.testing.assert_array_equal(out, _reference(view.numpy(), rows, 2.0, 0, 5))


@DEVICES
@pytest.mark.parametrize("lanes", [1, 4, 32])
def test_block_lanes_are_the_last_dimension_as_in_launch_tiled(device, lanes):
    x = torch.arange(3 * 37, dtype=torch.float64, device=device).reshape(3, 37)
    out = torch.zeros(3, dtype=torch.float64, device=device)
    launch(_lane_sums, 3, [x, out], device, block_dim=lanes)
    np.testing.assert_array_equal(out.cpu().numpy(), x.sum(dim=1).cpu().numpy())


def test_a_launch_without_threads_launches_nothing():
    out = torch.full((2, 5), 9.0, dtype=torch.float64)
    launch(_affine, (0, 5), [torch.zeros((2, 5, 3), dtype=torch.float64), torch.zeros(0, dtype=torch.int64), 1.0, 0,
                             out], "cpu")
    assert torch.all(out == 9.0)


@pytest.mark.parametrize("index, bad, words", [
    (0, lambda: torch.zeros((2, 5, 3), dtype=torch.float32), ["points", "torch.float32", "torch.float64"]),   # dtype
    (0, lambda: torch.zeros((2, 5, 4), dtype=torch.float64), ["points", "(2, 5, 4)", "(3,)"]),                # vector
    (0, lambda: torch.zeros((2, 3, 5), dtype=torch.float64).transpose(1, 2), ["points", "contiguous"]),       # strided
    (1, lambda: torch.zeros((2, 1), dtype=torch.int64), ["rows", "1 dimensions"]),                            # ndim
    (4, lambda: np.zeros((2, 5), dtype=np.float32), ["out", "float32"]),                                      # numpy
    pytest.param(4, lambda: torch.zeros((2, 5), dtype=torch.float64, device="cuda:0"), ["out", "cuda", "the CPU"],
                 marks=CUDA),                                                                                 # device
])
def test_arguments_that_do_not_match_the_kernel_are_refused_by_name(index, bad, words):
    args = [torch.zeros((2, 5, 3), dtype=torch.float64), torch.zeros(2, dtype=torch.int64), 1.0, 0,
            torch.zeros((2, 5), dtype=torch.float64)]
    args[index] = bad()
    with pytest.raises(TypeError) as err:
        launch(_affine, (2, 5), args, "cpu")
    for word in ["_affine", *words]:
        assert word in str(err.value)


def test_a_replayed_launch_keeps_only_its_last_arguments_alive():
    """The recorded launch holds the tensors of its last call (they may be in flight on a card), not
    those of earlier calls: a tensor launched once and replaced is freed."""
    import gc
    import weakref

    rows, out = torch.arange(2), torch.zeros((2, 5), dtype=torch.float64)
    first = torch.zeros((2, 5, 3), dtype=torch.float64)
    launch(_affine, (2, 5), [first, rows, 1.0, 0, out], "cpu")
    gone = weakref.ref(first)
    del first
    launch(_affine, (2, 5), [torch.ones((2, 5, 3), dtype=torch.float64), rows, 1.0, 0, out], "cpu")
    gc.collect()
    assert gone() is None and torch.all(out == 6.0)


def test_threads_launching_one_kernel_do_not_share_its_arguments():
    """Two threads replaying the same kernel with their own tensors each get their own results."""
    from concurrent.futures import ThreadPoolExecutor

    def run(k):
        points = torch.full((4, 5, 3), float(k), dtype=torch.float64)
        rows, out = torch.arange(4), torch.zeros((4, 5), dtype=torch.float64)
        for _ in range(200):
            launch(_affine, (4, 5), [points, rows, 1.0, 0, out], "cpu")
            if not torch.all(out == 6.0 * k):
                return False
        return True

    with ThreadPoolExecutor(2) as pool:
        assert all(pool.map(run, [1, 2, 3, 4]))
