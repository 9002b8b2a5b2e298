"""Rewards of Sec. IV-F: exact W1, clipping of each term, terminal ordering."""
import numpy as np
import pytest

from gsl_mujoco.config import ConfigError, RewardConfig
from gsl_mujoco.rewards import (posterior_shift, r_emd, r_prog, r_step, step_reward, terminal_reward,
                                wasserstein1_same_support, wasserstein1_weighted)

CFG = RewardConfig()


def test_w1_two_deltas_is_their_distance():
    w = np.ones((1, 1))
    assert wasserstein1_weighted([[2.0]], w, [[-1.5]], w) == pytest.approx([3.5])


def test_w1_shifted_distribution_equals_shift():
    rng = np.random.default_rng(0)
    x = rng.normal(size=(4, 50))
    w = rng.random((4, 50))
    shift = np.array([0.0, 0.3, -2.0, 7.5])
    np.testing.assert_allclose(wasserstein1_weighted(x + shift[:, None], w, x, w), np.abs(shift), atol=1e-12)


def test_w1_hand_case_mass_moves():
    # a: 1/2 at 0, 1/2 at 1; b: 1/4 at 0, 3/4 at 2. |F_a - F_b| = 1/4 on [0,1), 3/4 on [1,2) -> 1.
    got = wasserstein1_weighted([[0.0, 1.0]], [[1.0, 1.0]], [[0.0, 2.0]], [[1.0, 3.0]])
    assert got == pytest.approx([1.0])


def test_w1_matches_scipy_with_unequal_sizes():
    from scipy.stats import wasserstein_distance

    rng = np.random.default_rng(1)
    xa, wa, xb, wb = rng.normal(size=(3, 7)), rng.random((3, 7)), rng.normal(1, 2, (3, 11)), rng.random((3, 11))
    want = [wasserstein_distance(xa[i], xb[i], wa[i], wb[i]) for i in range(3)]
    np.testing.assert_allclose(wasserstein1_weighted(xa, wa, xb, wb), want, rtol=1e-12)


def test_w1_rejects_bad_weights():
    with pytest.raises(ValueError, match="w_a"):
        wasserstein1_weighted([[0.0]], [[-1.0]], [[0.0]], [[1.0]])
    with pytest.raises(ValueError, match="w_b"):
        wasserstein1_weighted([[0.0]], [[1.0]], [[0.0]], [[0.0]])


def test_posterior_shift_sums_coordinates():
    rng = np.random.default_rng(2)
    p = rng.normal(size=(2, 30, 3))
    w = rng.random((2, 30))
    move = np.array([[1.0, -2.0, 0.5], [0.0, 0.0, 3.0]])
    np.testing.assert_allclose(posterior_shift(p, w, p + move[:, None, :], w), [3.5, 3.0], atol=1e-12)


def test_same_support_w1_equals_the_merged_form():
    rng = np.random.default_rng(3)
    x = rng.normal(size=(4, 300))
    x[:, :20] = x[:, 20:40]                          # ties
    wa, wb = rng.random((2, 4, 300))
    np.testing.assert_allclose(wasserstein1_same_support(x, wa, wb), wasserstein1_weighted(x, wa, x, wb),
                               rtol=1e-10, atol=1e-14)


def test_posterior_shift_mixes_resampled_and_reweighted_worlds():
    rng = np.random.default_rng(4)
    prev = rng.normal(size=(3, 200, 3))
    now = prev.copy()
    now[1] += rng.normal(scale=0.5, size=(200, 3))    # world 1 resampled, worlds 0 and 2 reweighted
    w0, w1 = rng.random((2, 3, 200))
    want = sum(wasserstein1_weighted(now[:, :, d], w1, prev[:, :, d], w0) for d in range(3))
    np.testing.assert_allclose(posterior_shift(prev, w0, now, w1), want, rtol=1e-10, atol=1e-14)
    # a held sort of the current particles (ParticleFilter.axis_order) gives the same shift, bit for bit
    order, order_prev = (np.argsort(p, axis=1, kind="stable") for p in (now, prev))
    np.testing.assert_array_equal(posterior_shift(prev, w0, now, w1, order), posterior_shift(prev, w0, now, w1))
    np.testing.assert_array_equal(posterior_shift(prev, w0, now, w1, order, order_prev),
                                  posterior_shift(prev, w0, now, w1))
    with pytest.raises(ValueError, match="order_prev"):
        posterior_shift(prev, w0, now, w1, order, order_prev[:, :10])
    np.testing.assert_array_equal(posterior_shift(prev, w0, now, w1, worlds=[2, 1]),
                                  posterior_shift(prev, w0, now, w1)[[2, 1]])
    with pytest.raises(ValueError, match="order"):
        wasserstein1_same_support(now[:, :, 0], w0, w1, order[:, :10, 0])
    # the weights are normalised once for the 3 coordinates: the same bits as the per-coordinate forms
    kept = [0, 2]
    np.testing.assert_array_equal(posterior_shift(prev, w0, now, w1)[kept], sum(
        wasserstein1_same_support(now[kept, :, d], w1[kept], w0[kept]) for d in range(3)))
    np.testing.assert_array_equal(posterior_shift(prev, w0, now, w1)[1:2], sum(
        wasserstein1_weighted(now[1:2, :, d], w1[1:2], prev[1:2, :, d], w0[1:2]) for d in range(3)))
    with pytest.raises(ValueError, match="weights"):
        posterior_shift(prev, w0[:, :10], now, w1)
    # told which worlds moved, it skips the comparison and reads no old particles where none moved
    garbage = prev.copy()
    garbage[[0, 2]] = np.nan
    np.testing.assert_array_equal(posterior_shift(garbage, w0, now, w1, order, order_prev,
                                                  moved=[False, True, False]), posterior_shift(prev, w0, now, w1))
    with pytest.raises(ValueError, match="moved has 2 entries"):
        posterior_shift(prev, w0, now, w1, moved=[True, False])


@pytest.mark.parametrize("worlds, support", [(1, 1), (1, 2), (3, 7), (2, 8), (5, 129), (3, 300), (4, 2000),
                                              (2, 4000)])
def test_native_w1_sum_is_numpy_bit_for_bit(worlds, support):
    """w1_native.sorted_w1_sum, and merged_w1_sum over the support cut in two, give the numbers of the
    numpy formula (gathers, cumsum, diff and numpy's pairwise sum) over supports below, at and above
    numpy's pairwise block of 128, with ties."""
    from gsl_mujoco.w1_native import merged_w1_sum, sorted_w1_sum

    rng = np.random.default_rng(worlds * 10_000 + support)
    z = rng.normal(scale=30.0, size=(worlds, support, 3))
    z[:, : support // 4] = np.round(z[:, : support // 4])                       # ties
    wa, wb = rng.random((2, worlds, support)) * 10.0 ** rng.uniform(-4, 0, (2, worlds, support))
    signed = wa / wa.sum(axis=1, keepdims=True) - wb / wb.sum(axis=1, keepdims=True)
    sort = lambda x: np.argsort(x, axis=1, kind="stable")
    order = sort(z)
    want = np.zeros(worlds)
    for d in range(3):
        zs = np.take_along_axis(z[:, :, d], order[:, :, d], axis=1)
        cdf = np.cumsum(np.take_along_axis(signed, order[:, :, d], axis=1), axis=1)
        want += np.sum(np.abs(cdf[:, :-1]) * np.diff(zs, axis=1), axis=1)
    np.testing.assert_array_equal(sorted_w1_sum(z, order, signed), want)
    rows = np.arange(worlds)[::-2]                                  # a subset of the worlds, in any order
    np.testing.assert_array_equal(sorted_w1_sum(z, order, signed[rows], rows), want[rows])
    with pytest.raises(ValueError, match="must be"):
        sorted_w1_sum(z, order, signed[:, :-1])
    with pytest.raises(ValueError, match="rows"):
        sorted_w1_sum(z, order, signed, np.arange(worlds) + 1)
    # the same support as two halves, each in its own stable sort, merged (ties across the halves too)
    if support >= 2:
        z_a, z_b = z[:, : support // 2], z[:, support // 2:]
        np.testing.assert_array_equal(merged_w1_sum(z_a, sort(z_a), z_b, sort(z_b), signed), want)
        np.testing.assert_array_equal(merged_w1_sum(z_a, sort(z_a), z_b, sort(z_b), signed[rows], rows), want[rows])
        with pytest.raises(ValueError, match="must be"):
            merged_w1_sum(z_a, sort(z_a), z_b, sort(z_b), signed[:, 1:])


def test_r_emd_deadzone_gain_and_ceiling():
    cfg = RewardConfig(mu_w=0.5, delta_j=1.0, R_max=2.0)
    np.testing.assert_allclose(r_emd([0.5, 1.0, 3.0, 100.0], cfg), [0.0, 0.0, 1.0, 2.0])


def test_r_prog_value_and_clipping():
    cfg = RewardConfig(mu_p=2.0)
    theta = np.zeros((3, 3))
    r_prev = np.array([[10.0, 0, 0], [10.0, 0, 0], [10.0, 0, 0]])
    r = np.array([[9.8, 0, 0], [5.0, 0, 0], [20.0, 0, 0]])   # approach 0.2 m, 5 m, retreat 10 m
    np.testing.assert_allclose(r_prog(r_prev, r, theta, cfg), [0.4, 1.0, -1.0])


def test_r_step_clipped_to_r_cl():
    cfg = RewardConfig(R_cl=1.5, xi=-0.1)
    got = r_step(np.array([1.0, 0.0, 0.2]), np.array([1.0, -1.0, 0.1]), np.array([0.0, -3.0, -0.05]), cfg)
    np.testing.assert_allclose(got, [1.5, -1.5, 0.15])


def test_terminal_rewards_and_precedence():
    got = terminal_reward([True, False, False, False, True], [False, True, False, False, True],
                          [False, False, True, False, True], CFG)
    np.testing.assert_allclose(got, [CFG.R_plus, -CFG.R_o, -CFG.R_c, 0.0, -CFG.R_c])


def test_step_reward_total_and_terms():
    cfg = RewardConfig()
    r_prev = np.array([[10.0, 0, 5], [50.0, 0, 5]])
    r = np.array([[9.5, 0, 5], [50.0, 0, 5]])
    theta = np.array([[0.0, 0, 5], [0.0, 0, 5]])
    u_s = np.array([[0.0, 0, 0], [3.0, 4.0, 0]])
    total, terms = step_reward(cfg, np.array([5.5, 0.0]), r_prev, r, theta, u_s,
                               np.array([True, False]), np.array([False, True]), np.array([False, False]))
    assert set(terms) == {"w1", "prog", "time", "safety", "terminal"}
    np.testing.assert_allclose(terms["w1"], [cfg.mu_w * (5.5 - cfg.delta_j), 0.0])
    np.testing.assert_allclose(terms["prog"], [cfg.mu_p * 0.5, 0.0])
    np.testing.assert_allclose(terms["safety"], [0.0, -5.0 * cfg.lambda_s])
    step = terms["w1"] + terms["prog"] + terms["time"] + terms["safety"]
    np.testing.assert_allclose(total, np.clip(step, -cfg.R_cl, cfg.R_cl) + [cfg.R_plus, -cfg.R_o])


def test_step_reward_rejects_wrong_world_count():
    z = np.zeros((2, 3))
    with pytest.raises(ValueError, match="theta"):
        step_reward(CFG, np.zeros(2), z, z, np.zeros((3, 3)), z, *(np.zeros(2, bool),) * 3)


@pytest.mark.parametrize("kw, field", [
    (dict(R_plus=10.0, R_o=10.0), "R_plus"),
    (dict(R_o=4.0, R_c=5.0), "R_o"),
    (dict(R_c=2.0, R_cl=2.0), "R_c"),
    (dict(xi=0.0), "xi"),
    (dict(mu_w=-1.0), "mu_w"),
])
def test_config_validation_names_field(kw, field):
    with pytest.raises(ConfigError, match=field):
        RewardConfig(**kw)
