"""Meta-supervisor (Sec. IV-B): fusion, handover signals at onset/saturation, blend, stagnation override."""
import numpy as np
import pytest

from gsl_mujoco.config import ConfigError, SupervisorConfig
from gsl_mujoco.planning.supervisor import Supervisor, sigmoid

CFG = SupervisorConfig()


def test_fusion_limits_and_formula():
    sup = Supervisor(CFG, nworld=4)
    mle = np.array([[10.0, 20.0, 5.0]] * 4)
    pf = mle + np.array([[0.0, 0.0, 0.0], [500.0, 0.0, 0.0], [3.0, 4.0, 0.0], [300.0, 0.0, 0.0]])
    d_kl = np.zeros(4)
    active = np.array([True, True, True, False])
    th, w = sup.fuse(mle, pf, d_kl, active)
    np.testing.assert_allclose(th[0], mle[0])                        # equal estimates, KL = 0 -> theta_mle
    assert w[0] == pytest.approx(sigmoid(-CFG.d_sigma))              # the sigmoid alone, small
    np.testing.assert_allclose(th[1], pf[1], atol=1e-9)              # huge disagreement -> theta_pf
    assert w[2] == pytest.approx(0.5)                                # |gap| = 5 m = d_sigma: midpoint
    np.testing.assert_allclose(th[2], 0.5 * (mle[2] + pf[2]))
    assert w[3] == 0 and np.all(th[3] == mle[3])                     # PF inactive -> theta_mle
    pf[3] = np.nan                                                   # an inactive PF's outputs are not read
    th, w = sup.fuse(mle, pf, np.array([0.0, 0.0, 0.0, np.nan]), active)
    assert w[3] == 0 and np.all(th[3] == mle[3]) and np.all(np.isfinite(th))
    # a large KL alone pulls toward the PF even when the estimates nearly agree
    th, w = sup.fuse(mle, mle + [1.0, 0.0, 0.0], np.full(4, 60.0), np.ones(4, bool))
    np.testing.assert_allclose(w, 1.0 - np.exp(-(CFG.kappa_kl * 60.0 - CFG.b_kl)))
    np.testing.assert_allclose(th[:, 0], mle[:, 0] + w)


def test_kl_weight_onset_and_saturation():
    sup = Supervisor(CFG, nworld=4)
    onset = CFG.b_kl / CFG.kappa_kl
    w = sup.kl_weight([0.0, onset, onset + 1.0 / CFG.kappa_kl, 1e3])
    np.testing.assert_allclose(w, [0.0, 0.0, 1.0 - np.exp(-1.0), 1.0])


def test_proximity_and_void_weights_onset_and_saturation():
    sup = Supervisor(CFG, nworld=5)
    th = np.zeros((5, 3))
    dist = np.array([0.0, CFG.d_0, 0.5 * (CFG.d_0 + CFG.d_1), CFG.d_1, 10 * CFG.d_1])
    r = np.stack([dist * 0.6, dist * 0.8, np.zeros(5)], axis=1)
    np.testing.assert_allclose(sup.proximity_weight(r, th), [1.0, 1.0, 0.5, 0.0, 0.0], atol=1e-12)
    n = np.array([0, CFG.n_0, 0.5 * (CFG.n_0 + CFG.n_1), CFG.n_1, 10 * CFG.n_1])
    np.testing.assert_allclose(sup.void_weight(n), [0.0, 0.0, 0.5, 1.0, 1.0])


def test_action_weight_is_the_max_with_floor_and_proximity_scale():
    sup = Supervisor(CFG, nworld=4)
    far = np.array([[1000.0, 0.0, 0.0]] * 4)
    th = np.zeros((4, 3))
    r = far.copy()
    r[1] = 0.0                                                       # at the estimate: c_p * 1
    d_kl = np.array([0.0, 0.0, 100.0, 0.0])
    n_void = np.array([0, 0, 0, CFG.n_1])
    w = sup.action_weight(r, th, d_kl, n_void)
    np.testing.assert_allclose(w, [CFG.omega_fl, CFG.c_p, 1.0 - np.exp(-(CFG.kappa_kl * 100 - CFG.b_kl)), 1.0])


def test_blend_endpoints_and_midpoint():
    ve = np.array([[1.0, 2.0, 3.0]] * 3)
    vr = np.array([[-8.0, 0.0, 4.0]] * 3)
    out = Supervisor.blend(ve, vr, np.array([0.0, 1.0, 0.25]))
    np.testing.assert_allclose(out[0], ve[0])
    np.testing.assert_allclose(out[1], vr[1])
    np.testing.assert_allclose(out[2], 0.75 * ve[2] + 0.25 * vr[2])


def test_stagnation_override_triggers_after_n_stag_and_lasts_n_esc():
    cfg = SupervisorConfig(n_stag=5, n_esc=3, delta_stag=1.0)
    sup = Supervisor(cfg, nworld=2)
    th = np.zeros((2, 3))
    d_kl = np.zeros(2)
    n_void = np.zeros(2)
    far = 1000.0
    ws, overrides = [], []
    for k in range(20):
        # world 0 hovers (tiny jitter); world 1 flies at 0.8 m/step
        r = np.array([[far + 0.01 * (k % 2), 0.0, 30.0], [far + 0.8 * k, 0.0, 30.0]])
        w, info = sup.step(r, th, d_kl, n_void)
        ws.append(w)
        overrides.append(info["override"])
    ws = np.array(ws)
    ov = np.array(overrides)
    # world 0: history full after n_stag steps (k = 5); escape k = 5,6,7; history rebuilt k = 8..12; again k = 13..15
    expect = np.zeros(20, bool)
    expect[[5, 6, 7, 13, 14, 15]] = True
    np.testing.assert_array_equal(ov[:, 0], expect)
    np.testing.assert_allclose(ws[expect, 0], 1.0)
    np.testing.assert_allclose(ws[~expect, 0], cfg.omega_fl)
    assert not ov[:, 1].any()                                        # a moving drone is never overridden
    np.testing.assert_allclose(ws[:, 1], cfg.omega_fl)
    sup.reset(worlds=[0])
    w, info = sup.step(np.array([[far, 0.0, 30.0]] * 2), th, d_kl, n_void)
    assert not info["override"][0] and np.isnan(info["displacement"][0])


def test_dithering_in_place_counts_as_stagnation():
    cfg = SupervisorConfig(n_stag=4, n_esc=2, delta_stag=2.0)
    sup = Supervisor(cfg, nworld=1)
    hits = []
    for k in range(6):
        x = 0.8 * (k % 2)                                            # back and forth at full speed
        _, info = sup.step(np.array([[x, 0.0, 30.0]]), np.zeros((1, 3)), np.zeros(1), np.zeros(1))
        hits.append(bool(info["override"][0]))
    assert hits == [False, False, False, False, True, True]


def test_bad_inputs_are_rejected():
    with pytest.raises(ConfigError, match="d_1"):
        SupervisorConfig(d_0=10.0, d_1=5.0)
    with pytest.raises(ConfigError, match="n_1"):
        SupervisorConfig(n_0=20, n_1=20)
    sup = Supervisor(CFG, nworld=2)
    with pytest.raises(ValueError, match="d_kl"):
        sup.kl_weight([np.nan, 0.0])
    with pytest.raises(ValueError, match="theta_pf"):
        sup.fuse(np.zeros((2, 3)), np.zeros((3, 3)), np.zeros(2), np.ones(2, bool))
    with pytest.raises(ValueError, match="theta_pf"):
        sup.fuse(np.zeros((2, 3)), np.full((2, 3), np.nan), np.zeros(2), np.ones(2, bool))
