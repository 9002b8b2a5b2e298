"""warp_util.upload: host arrays as torch tensors on a device, in the order of the work on torch's
current stream (a GPU copies them by Warp, without synchronising the stream)."""
import numpy as np
import pytest
import torch
import warp as wp

from gsl_mujoco.warp_util import init_warp, priority_stream, upload

init_warp()
DEVICES = ["cpu", pytest.param("cuda:0", marks=pytest.mark.skipif(not wp.is_cuda_available(), reason="no CUDA device"))]


@pytest.mark.parametrize("device", DEVICES)
def test_upload_gives_the_values_dtype_and_shape(device):
    rng = np.random.default_rng(0)
    for x in (rng.normal(size=(5, 3)), rng.integers(-9, 9, size=7), rng.random(4) < 0.5, np.zeros((0, 3))):
        with priority_stream(device):
            t = upload(x, device)
        assert t.device == torch.device(device) and t.dtype == torch.from_numpy(x).dtype
        np.testing.assert_array_equal(t.cpu().numpy(), x)
    view = upload(np.arange(12.0).reshape(3, 4)[:, 1], device)          # a strided view of the host array
    np.testing.assert_array_equal(view.cpu().numpy(), [1.0, 5.0, 9.0])


@pytest.mark.parametrize("device", DEVICES)
def test_upload_is_ordered_with_the_work_queued_on_the_stream(device):
    """Work queued before the upload does not see it too early and work after it sees the values,
    while the host array is reused at once."""
    with priority_stream(device):
        acc = torch.zeros(1 << 22, dtype=torch.float64, device=device)
        for _ in range(20):
            acc += 1.0
        host = np.full(1 << 22, 2.0)
        t = upload(host, device)
        host[:] = -1.0                               # the copy was staged: the tensor keeps 2.0
        acc += t
    assert bool(torch.all(acc == 22.0))
