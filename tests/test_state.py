"""The 15-D state of Eq. (state) with the EMGR hint of Eq. (emgr_hint)."""
import numpy as np
import pytest

from gsl_mujoco.config import SensorConfig, StateConfig
from gsl_mujoco.state import STATE_DIM, STATE_HIGH, STATE_LOW, STATE_NAMES, build_state, emgr_hint, zeta_feature

CFG = StateConfig()
NP = 2000


def _inputs(n, rng):
    return dict(r=rng.uniform([0, 0, 4], [256, 128, 60], (n, 3)), wind=rng.normal(0, 4, (n, 3)),
                c_tilde=rng.uniform(0, 1, n), c_det=rng.integers(0, 2, n),
                v_emgr=rng.uniform(-8, 8, (n, 3)) / np.sqrt(3),
                d_kl=rng.exponential(3, n), entropy=rng.uniform(0, np.log(NP), n),
                n_void=rng.integers(0, 500, n), inv_trace=10 ** rng.uniform(4, 12, n))


def test_shape_dtype_names_and_bounds():
    assert len(STATE_NAMES) == STATE_DIM == 15 and len(set(STATE_NAMES)) == 15
    assert STATE_LOW.shape == STATE_HIGH.shape == (15,) and np.all(STATE_LOW < STATE_HIGH)
    s = build_state(**_inputs(500, np.random.default_rng(0)), n_particles=NP)
    assert s.shape == (500, 15) and s.dtype == np.float32
    assert np.all(s >= STATE_LOW) and np.all(s <= STATE_HIGH)
    # every feature spans a good part of its range on these inputs (none is stuck)
    assert np.all(s.max(axis=0) - s.min(axis=0) > 0.3)


def test_hand_checked_values_in_order():
    r = np.array([[128.0, 32.0, 64.0]])
    wind = np.array([[2.5, -5.0, 10.0]])                      # 0.5 -> 0.75, -1 -> 0, clipped 2 -> 1
    v = np.array([[8.0, -4.0, 0.0]])
    d_kl = np.array([1.25])                                    # hint gain exp(-(1.25 - 0.25)) = e^-1
    s = build_state(r, wind, [0.3], [1], v, d_kl, [np.log(NP) / 4], [50], [1e6], n_particles=NP)[0]
    e1 = np.exp(-1.0)
    expect = dict(r_x=0.5, r_y=0.25, r_z=0.5, u_x=0.75, u_y=0.0, u_z=1.0, c=0.3, c_det=1.0,
                  v_emgr_x=e1, v_emgr_y=-0.5 * e1, v_emgr_z=0.0, d_kl=1.25 / 5.0, entropy=0.25,
                  n_void=50 / 200, zeta_inv=0.5)
    for i, name in enumerate(STATE_NAMES):
        assert s[i] == pytest.approx(expect[name], rel=1e-6, abs=1e-7), name


def test_hint_deadzone_and_attenuation():
    v = np.array([[8.0, 0.0, 0.0]] * 3)
    h = emgr_hint(v, np.array([0.0, CFG.delta_h, CFG.delta_h + 2.0]), CFG)
    np.testing.assert_allclose(h[:, 0], [1.0, 1.0, np.exp(-2.0)])


def test_zeta_feature_limits():
    z = zeta_feature(np.array([0.0, 1.0 / 1e-12, CFG.zeta_sc]), CFG)
    assert z[0] == 1.0 and z[1] < 1e-5 and z[2] == pytest.approx(0.5)


def test_concentration_features_from_sensing_fit():
    from gsl_mujoco.sensing import compress, detected, signal
    cfg = SensorConfig()
    y = np.array([0.0, cfg.bias + 2e-4, cfg.bias + 1.0])
    sig = signal(y, cfg)
    s = build_state(np.full((3, 3), 10.0), np.zeros((3, 3)), compress(sig, cfg), detected(sig, cfg),
                    np.zeros((3, 3)), np.zeros(3), np.zeros(3), np.zeros(3), np.ones(3), n_particles=NP)
    np.testing.assert_allclose(s[:, 6], [0.0, np.log1p(2.0) / np.log1p(50.0), 1.0], rtol=1e-6)
    np.testing.assert_array_equal(s[:, 7], [0.0, 0.0, 1.0])   # 2e-4 < 3 sigma_e = 3e-4


def test_bad_inputs_are_rejected():
    args = _inputs(2, np.random.default_rng(1))
    with pytest.raises(ValueError, match="n_particles"):
        build_state(**args, n_particles=1)
    bad = dict(args, wind=np.zeros((3, 3)))
    with pytest.raises(ValueError, match="wind"):
        build_state(**bad, n_particles=NP)
    bad = dict(args, d_kl=np.array([np.nan, 0.0]))
    with pytest.raises(ValueError, match="d_kl"):
        build_state(**bad, n_particles=NP)
