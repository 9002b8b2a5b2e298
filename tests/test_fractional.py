"""Grünwald-Letnikov weights, Eq. (gl_weights), and the fractional wind filter."""
import numpy as np
import pytest

from gsl_mujoco.config import ConfigError
from gsl_mujoco.estimation.fractional import FractionalWindFilter, gl_weights


def test_alpha_zero_is_a_delta():
    np.testing.assert_array_equal(gl_weights(0.0, 6), [1, 0, 0, 0, 0, 0])


def test_known_weights_for_alpha_minus_half():
    # w_1 = 1 (1 - 0.5/1) = 0.5, w_2 = 0.5 (1 - 0.5/2) = 0.375, w_3 = 0.375 (1 - 0.5/3) = 0.3125;
    # sum = 2.1875, so the normalised weights are 16/35, 8/35, 6/35, 5/35.
    np.testing.assert_allclose(gl_weights(-0.5, 4), np.array([16, 8, 6, 5]) / 35, rtol=1e-14)


@pytest.mark.parametrize("alpha", [-0.9, -0.3, 0.0])
def test_weights_are_l1_normalised_and_decreasing(alpha):
    w = gl_weights(alpha, 50)
    assert np.abs(w).sum() == pytest.approx(1.0)
    assert np.all(np.diff(w) <= 0)


@pytest.mark.parametrize("alpha", [0.1, -0.95, float("nan")])
def test_alpha_outside_range_is_refused(alpha):
    with pytest.raises(ConfigError, match="alpha"):
        gl_weights(alpha, 4)
    with pytest.raises(ConfigError, match="alpha"):
        FractionalWindFilter(alpha, 10, 1)


def test_constant_wind_filters_to_itself():
    f = FractionalWindFilter(-0.7, 8, nworld=2)
    wind = np.array([[1.5, -0.3, 0.1], [0.0, 2.0, 0.0]])
    for _ in range(20):                                   # before and after the history wraps
        np.testing.assert_allclose(f.update(wind), wind, rtol=1e-12)


def test_filter_is_the_convolution_with_the_newest_sample_weighted_w0():
    alpha, length = -0.4, 5
    f = FractionalWindFilter(alpha, length, nworld=1)
    rng = np.random.default_rng(0)
    series = rng.normal(size=(12, 3))
    w = gl_weights(alpha, length)
    for k, u in enumerate(series):
        out = f.update(u[None])[0]
        if k >= length - 1:
            want = sum(w[j] * series[k - j] for j in range(length))
            np.testing.assert_allclose(out, want, rtol=1e-12)
    # alpha = 0 passes the newest sample through
    g = FractionalWindFilter(0.0, length, 1)
    for u in series:
        np.testing.assert_allclose(g.update(u[None])[0], u)


def test_worlds_reset_at_different_steps_filter_as_if_each_were_alone():
    """The worlds share the ring's write position; a world reset mid-run renormalises over its own
    samples only (the warm-up weights), exactly as a fresh one-world filter fed the same winds."""
    rng = np.random.default_rng(3)
    batched = FractionalWindFilter(-0.6, 7, nworld=3)
    alone = [FractionalWindFilter(-0.6, 7, nworld=1) for _ in range(3)]
    for k in range(30):
        for w, when in enumerate((None, 4, 11)):
            if k == when:
                batched.reset([w])
                alone[w] = FractionalWindFilter(-0.6, 7, nworld=1)
        wind = rng.normal(size=(3, 3))
        out = batched.update(wind)
        for w in range(3):
            np.testing.assert_allclose(out[w], alone[w].update(wind[w:w + 1])[0], rtol=1e-13, atol=1e-15)


def test_reset_one_world_forgets_its_history():
    f = FractionalWindFilter(-0.5, 6, nworld=2)
    for _ in range(6):
        f.update(np.array([[1.0, 0, 0], [2.0, 0, 0]]))
    f.reset([0])
    out = f.update(np.array([[5.0, 0, 0], [2.0, 0, 0]]))
    np.testing.assert_allclose(out, [[5.0, 0, 0], [2.0, 0, 0]])
    with pytest.raises(ConfigError):
        f.update(np.zeros((3, 3)))


def test_the_device_filter_gives_the_host_filters_winds():
    """DeviceFractionalWindFilter (torch) = FractionalWindFilter through the warm-up, the full ring
    and a reset of one world, to float64 round-off."""
    from gsl_mujoco.estimation.fractional import DeviceFractionalWindFilter

    rng = np.random.default_rng(2)
    host, device = FractionalWindFilter(-0.4, 30, 3), DeviceFractionalWindFilter(-0.4, 30, 3, "cpu")
    for k in range(80):
        if k == 50:
            host.reset([1])
            device.reset([1])
        wind = rng.normal(size=(3, 3))
        np.testing.assert_allclose(device.update(wind), host.update(wind), rtol=1e-12, atol=1e-14)
