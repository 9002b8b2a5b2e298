"""EMGR Gramians and planner (Sec. III-B) against analytic sensitivities."""
import numpy as np
import pytest

from gsl_mujoco.config import ConfigError, EMGRConfig
from gsl_mujoco.planning.emgr import (EMGRPlanner, ObservabilityGramian, candidate_directions, local_gramian,
                                      planning_sensitivity, sensitivity, singular_values)

SIG = np.array([6.0, 3.0, 2.0])       # widths of the analytic plume [m]
AMP = 2e-3                            # peak concentration [kg/m^3]


def gauss(points, thetas):
    """C(r; theta) = AMP exp(-sum (r - theta)^2 / (2 SIG^2)); points (W,P,3), thetas (W,H,3) -> (W,H,P)."""
    d = (points[:, None, :, :] - thetas[:, :, None, :]) / SIG
    return AMP * np.exp(-0.5 * np.sum(d * d, axis=-1))


def gauss_grad_r(points, theta):
    """Analytic dC/dr (W,P,3) = -dC/dtheta."""
    return -gauss(points, theta[:, None, :])[:, 0, :, None] * (points - theta[:, None, :]) / SIG ** 2


def test_sensitivity_is_exact_for_quadratic_in_theta():
    b = np.array([[2.0, 0.5, 0.0], [0.5, 1.0, -0.3], [0.0, -0.3, 3.0]])
    a = np.array([0.1, -0.2, 0.4])

    def quad(points, thetas):
        value = thetas @ a + np.einsum("whi,ij,whj->wh", thetas, b, thetas)               # (W,H)
        return np.broadcast_to(value[:, :, None], thetas.shape[:2] + points.shape[1:2]).copy()

    theta = np.array([[1.0, 2.0, 3.0], [-1.0, 0.5, 0.0]])
    r = np.zeros((2, 3))
    eps = 0.7
    phi = sensitivity(quad, r, theta, eps)
    np.testing.assert_allclose(phi, 2 * eps * (a + 2 * theta @ b), rtol=1e-12, atol=1e-12)


def test_local_gramian_matches_analytic_outer_product_of_gradient():
    rng = np.random.default_rng(3)
    theta = rng.uniform(20, 40, (5, 3))
    r = theta + rng.normal(0, 1, (5, 3)) * SIG
    eps = 1e-3
    loc = local_gramian(sensitivity(gauss, r, theta, eps), eps)
    g = -gauss_grad_r(r[:, None, :], theta)[:, 0]                        # dC/dtheta
    np.testing.assert_allclose(loc, g[:, :, None] * g[:, None, :], rtol=1e-5, atol=1e-16)
    assert np.all(np.abs(loc - loc.transpose(0, 2, 1)) == 0)


def test_planning_sensitivity_is_minus_theta_sensitivity_for_translation_invariant_plume():
    rng = np.random.default_rng(4)
    theta = rng.uniform(20, 40, (3, 3))
    pts = theta[:, None, :] + rng.normal(0, 3, (3, 7, 3))
    eps = 1e-3
    psi = planning_sensitivity(gauss, pts, theta, eps)
    np.testing.assert_allclose(psi, 2 * eps * gauss_grad_r(pts, theta), rtol=1e-5, atol=1e-18)
    phi = sensitivity(gauss, pts[:, 2], theta, eps)
    np.testing.assert_allclose(psi[:, 2], -phi, rtol=1e-9, atol=1e-18)


def test_forgetting_and_cumulative_arithmetic():
    cfg = EMGRConfig(gamma_w=0.9, eps=0.5)
    g = np.array([[1.0, 2.0, -1.0], [0.0, 3.0, 0.5]])
    gram = ObservabilityGramian(cfg, nworld=2)
    r = np.zeros((2, 3))
    th = np.ones((2, 3))
    outer = g[:, :, None] * g[:, None, :]
    linear = lambda p, t: np.broadcast_to(np.sum(t * g[:, None, :], axis=2)[:, :, None], t.shape[:2] + p.shape[1:2])
    for k in range(1, 8):
        w = gram.update(linear, r, th)
        np.testing.assert_allclose(w, outer * (1 - 0.9 ** k) / (1 - 0.9), rtol=1e-12)
        np.testing.assert_allclose(gram.Wc, outer * k, rtol=1e-12)
        np.testing.assert_allclose(gram.local, outer, rtol=1e-12)
    # inactive worlds keep their Gramians (no decay, no accumulation)
    before = gram.W.copy(), gram.Wc.copy()
    second = lambda p, t: np.broadcast_to(np.sum(t * g[1:, None, :], axis=2)[:, :, None], t.shape[:2] + p.shape[1:2])
    gram.update(second, r[1:], th[1:], worlds=[1])
    np.testing.assert_array_equal(gram.W[0], before[0][0])
    np.testing.assert_allclose(gram.W[1], 0.9 * before[0][1] + outer[1])
    np.testing.assert_allclose(gram.Wc[1], before[1][1] + outer[1])
    gram.reset(worlds=[1])
    assert np.all(gram.W[1] == 0) and np.all(gram.Wc[1] == 0) and np.any(gram.W[0] != 0)


def test_indices_of_known_matrices():
    cfg = EMGRConfig()
    gram = ObservabilityGramian(cfg, nworld=3)
    gram.W[0] = np.diag([4.0, 2.0, 0.5])
    rot = np.linalg.qr(np.random.default_rng(0).normal(size=(3, 3)))[0]
    gram.W[1] = rot @ np.diag([1e-6, 3e-6, 9e-6]) @ rot.T                  # same spectrum, rotated
    gram.Wc[:] = gram.W
    np.testing.assert_allclose(gram.unobservability_index[:2], [2.0, 1e6], rtol=1e-9)
    assert gram.unobservability_index[2] == pytest.approx(1.0 / cfg.eps_w)  # zero Gramian: floored, finite
    np.testing.assert_allclose(gram.inverse_trace, 1.0 / (np.array([6.5, 1.3e-5, 0.0]) + cfg.eps_w), rtol=1e-9)
    np.testing.assert_allclose(gram.cumulative_max_singular, [4.0, 9e-6, 0.0], rtol=1e-9, atol=1e-20)
    np.testing.assert_allclose(singular_values(gram.W[1]), [1e-6, 3e-6, 9e-6], rtol=1e-8)


def test_candidates_cover_sphere_and_respect_band_and_domain():
    dirs = candidate_directions(8, 45.0)
    assert dirs.shape == (26, 3)
    np.testing.assert_allclose(np.linalg.norm(dirs, axis=1), 1.0)
    np.testing.assert_allclose(dirs.sum(axis=0), 0.0, atol=1e-12)        # symmetric set
    planner = EMGRPlanner(EMGRConfig())
    r = np.array([[100.0, 60.0, 30.0], [1.0, 127.5, 4.2], [255.0, 0.5, 59.0]])
    c = planner.candidates(r)
    assert c.shape == (3, 26, 3)
    np.testing.assert_allclose(np.linalg.norm(c[0] - r[0], axis=1), 4.0)  # lookahead 5 * 0.8 m
    assert np.all(c[..., 2] >= 4.0) and np.all(c[..., 2] <= 60.0)
    assert np.all(c[..., 0] >= 0) and np.all(c[..., 0] <= 256) and np.all(c[..., 1] >= 0) and np.all(c[..., 1] <= 128)


def _brute_force_choice(cfg, cand, theta, gram):
    g = gauss_grad_r(cand, theta)                                        # psi / (2 eps)
    a = cfg.gamma_w * gram[:, None] + g[..., :, None] * g[..., None, :]
    return np.argmin(1.0 / np.maximum(np.linalg.eigvalsh(a)[..., 0], cfg.eps_w), axis=1)


def test_planner_picks_the_minimum_index_and_moves_toward_the_weak_direction():
    cfg = EMGRConfig(plan_eps=1e-3)
    planner = EMGRPlanner(cfg)
    theta = np.array([[120.0, 60.0, 20.0], [80.0, 40.0, 30.0], [120.0, 60.0, 56.0]])
    r = np.array([[125.0, 62.0, 20.5], [84.0, 37.0, 33.0], [123.0, 60.5, 59.5]])
    big = 1e-5
    gram = np.stack([np.diag([big, big, 0.0]),                 # z unobserved so far
                     np.diag([0.0, big, big]),                 # x unobserved so far
                     np.diag([big, 0.0, big])])                # y unobserved so far
    v = planner.velocity(gauss, r, theta, gram)
    idx = planner.index
    assert idx.shape == (3, 26)
    np.testing.assert_array_equal(idx[np.arange(3), planner.choice], idx.min(axis=1))
    np.testing.assert_array_equal(planner.min_index, idx.min(axis=1))
    np.testing.assert_array_equal(planner.choice, _brute_force_choice(cfg, planner.candidates(r), theta, gram))
    assert not planner.fallback.any()
    speed = np.linalg.norm(v, axis=1)
    assert np.all(speed <= cfg.v_max + 1e-9) and np.all(speed > 0)
    # the chosen step raises the weakest eigenvalue: it is larger than that of staying put
    g_here = gauss_grad_r(r[:, None, :], theta)[:, 0]
    cand = planner.candidates(r)[np.arange(3), planner.choice]
    g_go = gauss_grad_r(cand[:, None, :], theta)[:, 0]
    lam = lambda g: np.linalg.eigvalsh(cfg.gamma_w * gram + g[:, :, None] * g[:, None, :])[:, 0]
    assert np.all(lam(g_go) > lam(g_here))
    # flight band and domain hold for the next step and for the whole lookahead
    for t in (cfg.dt, cfg.lookahead * cfg.dt):
        nxt = r + v * t
        assert np.all(nxt[:, 2] >= 4.0 - 1e-9) and np.all(nxt[:, 2] <= 60.0 + 1e-9)


def test_planner_without_gramian_breaks_rank_one_ties_by_information():
    cfg = EMGRConfig(plan_eps=1e-3)
    planner = EMGRPlanner(cfg)
    theta = np.array([[120.0, 60.0, 20.0]])
    r = np.array([[126.0, 60.0, 20.0]])
    planner.velocity(gauss, r, theta)
    assert np.all(planner.index == 1.0 / cfg.eps_w)                     # rank-1 Psi: all indices tie
    g = gauss_grad_r(planner.candidates(r), theta)[0]
    assert planner.choice[0] == np.argmax(np.sum(g * g, axis=1))


def test_degenerate_far_field_flies_toward_estimate():
    cfg = EMGRConfig()
    planner = EMGRPlanner(cfg)
    zero = lambda p, t: np.zeros(t.shape[:2] + p.shape[1:2])
    r = np.array([[10.0, 10.0, 30.0], [100.0, 50.0, 10.0]])
    theta = np.array([[200.0, 100.0, 2.0], [100.3, 50.0, 10.2]])
    v = planner.velocity(zero, r, theta, np.zeros((2, 3, 3)))
    assert planner.fallback.all() and np.all(np.isfinite(v))
    target = np.array([[200.0, 100.0, 4.0], [100.3, 50.0, 10.2]])       # estimate clipped to the band
    d = target[0] - r[0]
    np.testing.assert_allclose(v[0], cfg.v_max * d / np.linalg.norm(d))
    np.testing.assert_allclose(v[1], (target[1] - r[1]) / cfg.dt)        # close: lands on it, below v_max
    assert np.linalg.norm(v[1]) < cfg.v_max


def test_bad_inputs_are_rejected():
    with pytest.raises(ConfigError, match="gamma_w"):
        EMGRConfig(gamma_w=1.5)
    with pytest.raises(ConfigError, match="elevation_deg"):
        EMGRConfig(elevation_deg=90.0)
    planner = EMGRPlanner()
    with pytest.raises(ValueError, match="theta_hat"):
        planner.velocity(gauss, np.zeros((2, 3)), np.zeros((3, 3)))
    with pytest.raises(ValueError, match="gramian"):
        planner.velocity(gauss, np.zeros((2, 3)), np.zeros((2, 3)), np.zeros((2, 3)))
    with pytest.raises(ValueError, match="r has shape"):
        ObservabilityGramian(nworld=2).update(gauss, np.zeros((2, 2)), np.zeros((2, 3)))


def test_planner_on_the_forward_model_reaches_a_correctly_estimated_source():
    """With theta_hat = theta (no Gramian bias) the E-optimal planner flies from 40 m downwind to within
    d_conv = 5 m of the source on the estimators' plume model, whatever the wind direction."""
    from gsl_mujoco.config import PlumeConfig
    from gsl_mujoco.estimation.forward import ForwardModel

    fm = ForwardModel(PlumeConfig())
    rng = np.random.default_rng(1)
    n = 12
    ang = rng.uniform(0, 2 * np.pi, n)
    down = np.column_stack([np.cos(ang), np.sin(ang), np.zeros(n)])
    wind = 1.5 * down
    theta = np.column_stack([rng.uniform(80, 176, n), rng.uniform(40, 88, n), rng.uniform(0, 12, n)])
    r = theta + 40 * down + 5 * np.column_stack([-down[:, 1], down[:, 0], np.zeros(n)])
    r[:, 2] = 28.0
    conc = lambda p, t: fm.predict(p, wind, t)
    cfg = EMGRConfig()
    gram, planner = ObservabilityGramian(cfg, n), EMGRPlanner(cfg)
    closest = np.full(n, np.inf)
    for _ in range(500):
        gram.update(conc, r, theta)
        v = planner.velocity(conc, r, theta, gram.W)
        assert np.all(np.linalg.norm(v, axis=1) <= cfg.v_max + 1e-9)
        r = r + v * cfg.dt
        assert np.all(r[:, 2] >= 4.0 - 1e-9) and np.all(r[:, 2] <= 60.0 + 1e-9)
        closest = np.minimum(closest, np.linalg.norm(r - theta, axis=1))
    assert np.all(closest < 5.0)
    assert np.all(np.linalg.eigvalsh(gram.W)[:, 0] > -1e-12 * np.trace(gram.W, axis1=1, axis2=2))  # PSD
    assert np.all(gram.cumulative_max_singular >= np.linalg.eigvalsh(gram.W)[:, -1])        # Wc >= W


def test_the_device_planner_gives_the_host_planners_velocities():
    """DeviceEMGRPlanner (torch, forward.backend 'warp') = EMGRPlanner over the same float32 forward
    kernel, with and without a Gramian, including drones far from any plume (the fallback)."""
    import torch

    from gsl_mujoco.config import ForwardConfig, PlumeConfig
    from gsl_mujoco.estimation.forward import ForwardModel
    from gsl_mujoco.planning.emgr_device import DeviceEMGRPlanner

    rng = np.random.default_rng(6)
    model, cfg = ForwardModel(PlumeConfig(), ForwardConfig(backend="warp")), EMGRConfig()
    n = 40
    theta = np.stack([rng.uniform(40, 200, n), rng.uniform(20, 100, n), rng.uniform(0, 10, n)], 1)
    wind = np.stack([rng.uniform(0.5, 2.5, n), rng.uniform(-1, 1, n), np.zeros(n)], 1)
    r = theta + np.stack([rng.uniform(-10, 60, n), rng.uniform(-20, 20, n), rng.uniform(4, 15, n)], 1)
    r[:5] = theta[:5] - 30.0 * wind[:5] / np.linalg.norm(wind[:5], axis=1, keepdims=True)   # upwind: fallback
    r[:5, 2] = 50.0
    r = np.clip(r, (0, 0, 4), (256, 128, 60))
    g = rng.normal(size=(n, 3, 3)) * 1e-9
    g = g @ np.transpose(g, (0, 2, 1))
    host = EMGRPlanner(cfg, (256, 128, 128), (4, 60))
    device = DeviceEMGRPlanner(cfg, (256, 128, 128), (4, 60), "cpu")
    wind_t = torch.as_tensor(wind)
    for gram in (None, g):
        want = host.velocity(lambda p, t: model.predict(p, wind, t), r, theta, gram)
        got = device.velocity(lambda p, t: model.predict_on_device(p, wind_t, t), r, theta, gram)
        np.testing.assert_allclose(got, want, rtol=1e-9, atol=1e-12)
        np.testing.assert_array_equal(device.choice.numpy(), host.choice)
        assert host.fallback[:5].all() and not host.fallback.all()
