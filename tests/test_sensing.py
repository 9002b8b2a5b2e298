"""Sensor model, Eq. (observation_model), and the concentration features of Eq. (state)."""
import math

import numpy as np
import pytest

from gsl_mujoco.config import ConfigError, SensorConfig
from gsl_mujoco.sensing import Sensor, compress, detected, signal

CFG = SensorConfig()


@pytest.mark.parametrize("device", [None, "cpu"], ids=["numpy", "philox"])
def test_reading_mean_and_std(device):
    sensor = Sensor(CFG, nworld=3, seed=1, device=device)
    conc = np.array([0.0, 2e-4, 3e-3])
    y = np.stack([sensor.measure(conc) for _ in range(20000)])
    np.testing.assert_allclose(y.mean(0), conc + CFG.bias, atol=4 * CFG.noise_std / math.sqrt(20000))
    np.testing.assert_allclose(y.std(0), CFG.noise_std, rtol=0.03)


@pytest.mark.parametrize("device", [None, "cpu"], ids=["numpy", "philox"])
def test_noise_is_seeded_per_world(device):
    a = Sensor(CFG, 2, seed=[4, 5], device=device).measure(np.zeros((2, 100)))
    b = Sensor(CFG, 2, seed=[4, 5], device=device).measure(np.zeros((2, 100)))
    c = Sensor(CFG, 2, seed=[4, 6], device=device).measure(np.zeros((2, 100)))
    np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(a[0], c[0])
    assert not np.allclose(a[1], c[1])
    d = Sensor(CFG, 2, seed=4, device=device).measure(np.zeros((2, 100)))
    assert not np.allclose(d[0], d[1])          # one int seed still gives independent worlds


@pytest.mark.parametrize("device", [None, "cpu"], ids=["numpy", "philox"])
def test_reading_some_worlds_draws_from_their_streams_only(device):
    """measure(C, worlds) gives those worlds the readings measure(C) would and leaves the other
    worlds' streams where they were."""
    every = Sensor(CFG, 3, seed=[4, 5, 6], device=device)
    some = Sensor(CFG, 3, seed=[4, 5, 6], device=device)
    first = every.measure(np.zeros((3, 10)))
    np.testing.assert_array_equal(some.measure(np.zeros((1, 10)), worlds=[2]), first[2:])
    second = every.measure(np.zeros((3, 10)))
    # worlds 0 and 1 draw their first numbers now; world 2 its second
    np.testing.assert_array_equal(some.measure(np.zeros((3, 10))), np.stack([first[0], first[1], second[2]]))
    with pytest.raises(ConfigError, match=r"true_conc has shape \(3, 10\), expected \(2, ...\)"):
        some.measure(np.zeros((3, 10)), worlds=[0, 1])


def test_signal_detection_compression_hand_values():
    b, se = CFG.bias, CFG.noise_std
    np.testing.assert_allclose(signal([0.0, b, b + 5e-4], CFG), [0.0, 0.0, 5e-4], atol=1e-18)
    np.testing.assert_array_equal(detected([3 * se * 0.99, 3 * se * 1.01, 0.0], CFG), [False, True, False])
    # kappa_c = 1e-4, c_ceil = 5e-3: ln(1 + 50) = 3.931826; sig = 1e-4 -> ln 2 / ln 51 = 0.1762914
    np.testing.assert_allclose(compress([0.0, 1e-4, 5e-3, 1.0], CFG), [0.0, 0.1762914, 1.0, 1.0], rtol=1e-6)
    np.testing.assert_allclose(compress([1.7e-3], CFG), [math.log(18.0) / math.log(51.0)], rtol=1e-12)


def test_bad_input_raises():
    with pytest.raises(ConfigError, match="true_conc"):
        Sensor(CFG, 2).measure(np.zeros(3))
    with pytest.raises(ConfigError, match="seed"):
        Sensor(CFG, 2, seed=[1, 2, 3])
