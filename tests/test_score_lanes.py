"""The MLE's scores and rankings with a block of lanes per hypothesis (forward_kernels.SCORE_LANES, a
card's layout), on the CPU, whose Warp blocks honour block_dim (warp_util.init_warp), and on a card
where there is one: the same picks as one lane and as numpy's stable sort, and the same Eq.
(proj_mle) scores up to the order of the float64 sums."""
import numpy as np
import pytest
import warp as wp

from gsl_mujoco.config import ForwardConfig, PlumeConfig
from gsl_mujoco.estimation import forward_kernels as K
from gsl_mujoco.estimation.forward import ForwardModel
from gsl_mujoco.estimation.mle import centred, projected_correlation
from gsl_mujoco.estimation.mle_device import top_of_candidates
from gsl_mujoco.warp_util import init_warp

init_warp()
PLUME = PlumeConfig()
CUDA = pytest.mark.skipif(not wp.is_cuda_available(), reason="no CUDA device")


@pytest.mark.parametrize("device, lanes", [("cpu", 1), ("cpu", K.SCORE_LANES),
                                           pytest.param("cuda", K.SCORE_LANES, marks=CUDA)])
def test_top_of_candidates_ranks_as_a_stable_sort(device, lanes):
    """The k best by score descending, equal scores by index, NaN last: numpy's stable argsort of -score
    with NaN as -inf, for ties inside and across the lanes' strides and for fewer candidates than lanes."""
    rng = np.random.default_rng(0)
    for hyps, k in ((2048, 3), (81, 3), (20, 5)):
        score = np.round(rng.normal(size=(4, hyps)), 1)                # many ties
        score[0, :] = 0.5
        score[1, rng.integers(0, hyps, 5)] = np.nan
        score[2, :] = np.nan
        cand = rng.normal(size=(4, hyps, 3))
        centres = wp.zeros((4, k), dtype=wp.vec3d, device=device)
        wp.launch_tiled(top_of_candidates, dim=4, block_dim=lanes, device=device,
                        inputs=[wp.array(score, dtype=wp.float64, device=device),
                                wp.array(cand, dtype=wp.vec3d, device=device), centres])
        order = np.argsort(-np.where(np.isnan(score), -np.inf, score), axis=1, kind="stable")[:, :k]
        np.testing.assert_array_equal(centres.numpy(), np.take_along_axis(cand, order[:, :, None], 1))


@pytest.mark.parametrize("device", ["cpu", pytest.param("cuda", marks=CUDA)])
def test_correlation_over_lanes_is_the_one_lane_score(device):
    """Eq. (proj_mle) of hypotheses against windows with empty and partly masked rows: the lanes'
    strided sums give the one-lane score up to float64 round-off, and both the numpy score."""
    model = ForwardModel(PLUME, ForwardConfig(backend="warp"), device)
    rng = np.random.default_rng(1)
    W, N, H = 3, 200, 40
    pts = rng.uniform([40, 30, 2], [200, 100, 20], (W, N, 3))
    wind = rng.normal([1.5, 0.2, 0.0], 0.3, (W, N, 3))
    theta = rng.uniform([0, 20, 0], [120, 110, 6], (W, H, 3))
    y = ForwardModel(PLUME).predict(pts, wind, theta[:, :1])[:, 0] + rng.normal(0, 1e-5, (W, N))
    mask = np.ones((W, N), bool)
    mask[1, 120:] = False
    mask[2, :] = False
    window = model.upload_window(centred(y, mask.astype(float)), mask, pts, wind)
    packed = wp.array(np.concatenate([theta, np.ones((W, H, 1))], axis=2).astype(np.float32), dtype=float,
                      device=device)
    scores = {}
    for lanes in (1, K.SCORE_LANES):
        out = wp.zeros((W, H), dtype=wp.float64, device=device)
        wp.launch_tiled(K.correlation, dim=(W, H), block_dim=lanes, device=device,
                        inputs=[window, packed, 1e-12, 0, model.params], outputs=[out])
        scores[lanes] = out.numpy()
    np.testing.assert_allclose(scores[K.SCORE_LANES], scores[1], rtol=1e-12, atol=0.0)
    assert np.all(scores[1][:2] > 0) and np.all(scores[1][2] == 0)
    want = projected_correlation(y, ForwardModel(PLUME).predict(pts, wind, theta), 1e-12, mask, False)
    np.testing.assert_allclose(scores[1], want, rtol=2e-4, atol=1e-6 * want.max())
