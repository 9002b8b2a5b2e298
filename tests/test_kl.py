"""KL mismatch detector, Eqs. (softmax_kl, kl_mismatch)."""
import numpy as np
import pytest

from gsl_mujoco.config import ConfigError, ForwardConfig, KLConfig, MLEConfig, PlumeConfig
from gsl_mujoco.estimation.forward import ForwardModel
from gsl_mujoco.estimation.kl import kl_mismatch, min_max, window_mismatch
from gsl_mujoco.estimation.mle import MLE


def test_min_max_rows_and_constant_rows():
    x = np.array([[2.0, 4.0, 3.0], [5.0, 5.0, 5.0]])
    np.testing.assert_allclose(min_max(x), [[0.0, 1.0, 0.5], [0.0, 0.0, 0.0]])
    m = np.array([[True, False, True], [True, True, True]])
    np.testing.assert_allclose(min_max(x, m), [[0.0, 0.0, 1.0], [0.0, 0.0, 0.0]])


def test_zero_for_identical_and_affine_copies():
    rng = np.random.default_rng(0)
    obs = rng.random((4, 30))
    np.testing.assert_allclose(kl_mismatch(obs, obs, 0.2), 0.0, atol=1e-12)
    np.testing.assert_allclose(kl_mismatch(obs, 3.0 * obs + 1e-3, 0.2), 0.0, atol=1e-12)   # min-max


def test_nonnegative_and_matches_direct_formula():
    rng = np.random.default_rng(1)
    obs, pred = rng.random((50, 20)) * 1e-3, rng.random((50, 20)) * 1e-3
    d = kl_mismatch(obs, pred, 0.3)
    assert np.all(d >= 0) and np.all(d > 0)
    q = np.exp(min_max(obs) / 0.3)
    q /= q.sum(1, keepdims=True)
    p = np.exp(min_max(pred) / 0.3)
    p /= p.sum(1, keepdims=True)
    np.testing.assert_allclose(d, np.sum(q * np.log(q / p), axis=1), rtol=1e-10)


def test_grows_monotonically_with_shift():
    j = np.arange(60)
    bump = lambda c: np.exp(-0.5 * ((j - c) / 4.0) ** 2)
    obs = np.tile(bump(20.0), (12, 1))
    pred = np.stack([bump(20.0 + s) for s in range(12)])
    d = kl_mismatch(obs, pred, 0.2)
    assert d[0] == pytest.approx(0.0, abs=1e-12)
    assert np.all(np.diff(d) > 0)
    # a sharper temperature makes the same mismatch larger
    assert np.all(kl_mismatch(obs, pred, 0.1)[1:] > d[1:])


def test_mask_drops_entries():
    rng = np.random.default_rng(2)
    obs, pred = rng.random((2, 10)), rng.random((2, 10))
    m = np.zeros((2, 10), bool)
    m[:, :6] = True
    np.testing.assert_allclose(kl_mismatch(obs, pred, 0.2, m), kl_mismatch(obs[:, :6], pred[:, :6], 0.2))
    assert kl_mismatch(obs, pred, 0.2, np.zeros((2, 10), bool)).tolist() == [0.0, 0.0]
    with pytest.raises(ValueError):
        kl_mismatch(obs, pred, 0.0)


def test_window_mismatch_small_at_truth_large_elsewhere():
    plume = PlumeConfig()
    model = ForwardModel(plume)
    mle = MLE(MLEConfig(alpha=0.0, window=80), plume, nworld=1)
    src, wind = np.array([[100.0, 60.0, 4.0]]), np.array([[1.5, 0.0, 0.0]])
    for c in np.linspace(-25, 25, 80):
        r = np.array([[125.0, 60.0 + c, 6.0]])
        mle.add(model.at(r[:, None], wind, src)[:, 0], r, wind)
    cfg = KLConfig(buffer=60)
    at_truth = window_mismatch(mle.newest([0], cfg.buffer), src, model, cfg)
    wrong = window_mismatch(mle.newest([0], cfg.buffer), src + [[0.0, 15.0, 0.0]], model, cfg)
    assert at_truth[0] < 1e-6 and wrong[0] > 0.5
    with pytest.raises(ConfigError, match="tau"):
        KLConfig(tau=0.0)


def test_window_mismatch_on_the_warp_backend_packs_each_world_s_samples():
    """The warp backend's path (one packed upload, predictions and KL on the model's device) scores
    each world as kl_mismatch does on that model's own predictions: windows of different fill (one
    empty) and a wrong hypothesis per world, so a swapped or shifted row would show."""
    plume, cfg = PlumeConfig(), KLConfig(buffer=30)
    model = ForwardModel(plume, ForwardConfig(backend="warp"))
    mle = MLE(MLEConfig(alpha=0.0, window=40), plume, nworld=3, forward_cfg=ForwardConfig(backend="warp"))
    src, wind = np.array([[100.0, 60.0, 4.0], [90.0, 50.0, 2.0], [120.0, 70.0, 6.0]]), np.full((3, 3), [1.5, 0.2, 0.0])
    for i, c in enumerate(np.linspace(-25, 25, 40)):
        r = src + [25.0, c, 2.0]
        mle.add(model.at(r[:, None], wind, src)[:, 0], r, wind, mask=np.array([True, i < 12, False]))
    samples = mle.newest([0, 1, 2], cfg.buffer)
    theta = src + [[0.0, 6.0, 0.0], [3.0, -4.0, 1.0], [0.0, 0.0, 0.0]]
    pred = model.predict(samples["r"], samples["wind"], theta[:, None, :])[:, 0, :]
    want = kl_mismatch(samples["y"], pred, cfg.tau, samples["mask"])
    got = window_mismatch(samples, theta, model, cfg)
    assert want[0] > 0.1 and want[1] > 1e-3 and want[2] == 0.0
    np.testing.assert_allclose(got, want, rtol=1e-12, atol=0.0)


def test_kl_mismatch_takes_any_float_dtype_and_rejects_bad_masks():
    obs = np.random.default_rng(0).random((2, 8)).astype(np.float32)
    np.testing.assert_allclose(kl_mismatch(obs, obs[:, ::-1], 0.2), kl_mismatch(obs.astype(float), obs[:, ::-1], 0.2))
    with pytest.raises(ValueError, match="mask"):
        kl_mismatch(obs, obs, 0.2, np.ones((2, 7), bool))
