"""Particle filter, Eq. (pf_update): concentration on a synthetic source, ESS and resampling,
robustness of the weights, systematic resampling."""
import numpy as np
import pytest

from gsl_mujoco.config import ConfigError, ParticleFilterConfig, PlumeConfig, SensorConfig
from gsl_mujoco.estimation.forward import ForwardModel
from gsl_mujoco.estimation.particle_filter import ParticleFilter, systematic_resample
from gsl_mujoco.estimation.particle_filter_device import DeviceParticleFilter

PLUME = PlumeConfig()
SENSOR = SensorConfig()


def lawnmower(src, wind):
    ex = wind / np.linalg.norm(wind, axis=1, keepdims=True)
    ey = np.stack([-ex[:, 1], ex[:, 0], np.zeros(len(src))], 1)
    for leg, s in enumerate(np.linspace(0, 40, 5)):
        for c in np.linspace(-30, 30, 40) * (1 if leg % 2 == 0 else -1):
            r = src + s * ex + c * ey
            r[:, 2] = 4 + 2 * leg
            yield r


def test_concentrates_on_the_true_source():
    rng = np.random.default_rng(0)
    src = np.array([[100.0, 60.0, 4.0], [180.0, 40.0, 9.0]])
    wind = np.array([[1.5, 0.4, 0.0], [-1.0, 1.2, 0.0]])
    pf = ParticleFilter(ParticleFilterConfig(particles=3000), PLUME, nworld=2, seed=1)
    model = ForwardModel(PLUME)
    h0 = pf.entropy.copy()
    np.testing.assert_allclose(h0, np.log(3000))
    err0 = np.linalg.norm(pf.estimate - src, axis=1)
    resampled = 0
    for r in lawnmower(src, wind):
        y = model.at(r[:, None], wind, src)[:, 0] + SENSOR.bias + SENSOR.noise_std * rng.normal(size=2)
        pf.update(y, r, wind)
        resampled += pf.resampled
        assert np.all(np.isfinite(pf.weights)) and np.allclose(pf.weights.sum(1), 1)
    err = np.linalg.norm(pf.estimate - src, axis=1)
    print("PF posterior-mean error [m]:", err.round(2), "from", err0.round(1), "entropy", h0, "->", pf.entropy)
    assert np.all(err < 3.0) and np.all(err < err0)
    # the weight entropy -sum w ln w restarts at ln N_p after each resampling; the entropy of the
    # binned posterior measures the concentration across resamplings
    assert np.all(pf.spatial_entropy < np.log(32 * 16 * 4) - 4.0)
    assert np.all(resampled > 0)
    assert np.all(pf.particles >= pf.bounds[:, 0]) and np.all(pf.particles <= pf.bounds[:, 1])


def test_cached_summaries_are_those_of_the_particles_through_updates_resamplings_and_resets():
    """The cached per-coordinate sort (for the W1 reward) always equals a fresh stable argsort, the
    cached estimate and entropy equal those of the whole ensemble bit for bit (world 2 skips every
    other update, so its cache stands), and `before` holds what the filter was before each update."""
    src, wind = np.array([[100.0, 60.0, 4.0]] * 3), np.array([[1.5, 0.4, 0.0]] * 3)
    model = ForwardModel(PLUME)
    pf = ParticleFilter(ParticleFilterConfig(particles=500), PLUME, nworld=3, seed=4)
    resampled = np.zeros(3, int)
    for step, r in enumerate(lawnmower(src, wind)):
        y = model.at(r[:, None], wind, src)[:, 0] + SENSOR.bias
        mask = np.array([True, True, step % 2 == 0])
        particles, weights, order = pf.particles.copy(), pf.weights.copy(), pf.axis_order.copy()
        pf.update(y, r, wind, mask=mask)
        resampled += pf.resampled
        # `before`: the posterior just before this update, where it ran (particles where they moved)
        p_before, w_before, o_before = pf.before
        np.testing.assert_array_equal(w_before[mask], weights[mask])
        np.testing.assert_array_equal(p_before[pf.resampled], particles[pf.resampled])
        np.testing.assert_array_equal(o_before[pf.resampled], order[pf.resampled])
        assert np.array_equal(pf.particles[mask & ~pf.resampled], particles[mask & ~pf.resampled])
        if step == 30:
            pf.reset([1])
        np.testing.assert_array_equal(pf.axis_order, np.argsort(pf.particles, axis=1, kind="stable"))
        w = pf.weights
        np.testing.assert_array_equal(pf.estimate, np.einsum("wn,wnc->wc", w, pf.particles))
        np.testing.assert_array_equal(pf.entropy, -np.sum(np.where(w > 0, w * np.log(np.where(w > 0, w, 1.0)), 0.0),
                                                          axis=1))
    assert np.all(resampled > 0)


def test_ess_drops_and_resampling_restores_it():
    src = np.array([[100.0, 60.0, 4.0]])
    wind = np.array([[1.5, 0.0, 0.0]])
    model = ForwardModel(PLUME)
    path = [np.array([[100.0 + s, 60.0 + c, 6.0]]) for s in (10.0, 20.0) for c in np.linspace(-15, 15, 8)]
    never = ParticleFilter(ParticleFilterConfig(particles=2000, ess_threshold=0.0), PLUME, 1, seed=2)
    cfg = ParticleFilterConfig(particles=2000, ess_threshold=0.5)
    pf = ParticleFilter(cfg, PLUME, 1, seed=2)
    n_prior = (cfg.prior_fraction + cfg.anchor_fraction) * 2000   # light particles after each resampling
    ess_after = 1.0 / ((1 - cfg.prior_mass) ** 2 / (2000 - n_prior) + cfg.prior_mass ** 2 / n_prior)
    ess, restored = [never.ess[0]], 0
    for r in path:
        y = model.at(r[:, None], wind, src)[:, 0] + SENSOR.bias
        never.update(y, r, wind)
        assert not never.resampled[0]
        ess.append(never.ess[0])
        pf.update(y, r, wind)
        if pf.resampled[0]:
            restored += 1
            assert pf.ess[0] == pytest.approx(ess_after)
        else:
            assert pf.ess[0] >= 0.5 * 2000
    assert ess[0] == pytest.approx(2000) and min(ess) < 0.1 * 2000    # the weights degenerate ...
    assert restored >= 1                                               # ... and resampling restores ESS
    pf.update(y, r, wind, mask=np.array([False]))           # masked: nothing changes, no resampling
    assert not pf.resampled[0]


@pytest.mark.parametrize("y", [1e300, -1e300, np.inf, -np.inf, np.nan, 1e6])
def test_weights_never_nan_even_for_absurd_measurements(y):
    pf = ParticleFilter(ParticleFilterConfig(particles=500), PLUME, nworld=2, seed=3)
    r = np.array([[100.0, 60.0, 5.0], [np.nan, 60.0, 5.0]])
    wind = np.array([[1.5, 0.0, 0.0], [1e30, 0.0, 0.0]])
    for _ in range(3):
        pf.update(np.array([y, y]), r, wind)
        assert np.all(np.isfinite(pf.weights)) and np.allclose(pf.weights.sum(1), 1.0)
        assert np.all(np.isfinite(pf.estimate)) and np.all(np.isfinite(pf.entropy))


def test_weight_entropy_decreases_without_resampling():
    src = np.array([[100.0, 60.0, 4.0]])
    wind = np.array([[1.5, 0.0, 0.0]])
    model = ForwardModel(PLUME)
    pf = ParticleFilter(ParticleFilterConfig(particles=2000, ess_threshold=0.0), PLUME, 1, seed=5)
    h = [pf.entropy[0]]
    for c in np.linspace(-20, 20, 15):
        r = np.array([[120.0, 60.0 + c, 6.0]])
        pf.update(model.at(r[:, None], wind, src)[:, 0] + SENSOR.bias, r, wind)
        h.append(pf.entropy[0])
    assert h[0] == pytest.approx(np.log(2000)) and h[-1] < h[0] - 1.0
    assert np.all(np.diff(h)[:3] < 0)


def test_systematic_resampling_counts():
    w = np.array([[0.5, 0.25, 0.25, 0.0], [0.0, 0.0, 1.0, 0.0]])
    idx = systematic_resample(w, np.random.default_rng(0).random(2))
    np.testing.assert_array_equal(np.bincount(idx[0], minlength=4), [2, 1, 1, 0])
    np.testing.assert_array_equal(idx[1], [2, 2, 2, 2])
    rng = np.random.default_rng(1)
    w = rng.random((3, 1000))
    w /= w.sum(1, keepdims=True)
    counts = np.stack([np.bincount(i, minlength=1000) for i in systematic_resample(w, rng.random(3))])
    assert np.all(np.abs(counts - 1000 * w) < 1.0 + 1e-9)   # each count is floor or ceil of N w


def test_reset_and_config_checks():
    pf = ParticleFilter(ParticleFilterConfig(particles=100), PLUME, nworld=2, seed=4,
                        bounds=((10, 20), (30, 40), (0, 5)))
    assert np.all(pf.particles[..., 0] >= 10) and np.all(pf.particles[..., 0] <= 20)
    pf.weights[1] = np.eye(100)[0]
    pf.reset([1])
    np.testing.assert_allclose(pf.weights[1], 0.01)
    with pytest.raises(ConfigError, match="ess_threshold"):
        ParticleFilterConfig(ess_threshold=1.5)
    with pytest.raises(ConfigError, match="particles"):
        ParticleFilterConfig(particles=1)


def test_worlds_draw_from_their_own_streams():
    """A world's particles depend only on its own seed, not on what other worlds do."""
    cfg = ParticleFilterConfig(particles=200)
    a = ParticleFilter(cfg, PLUME, nworld=2, seed=[7, 8])
    b = ParticleFilter(cfg, PLUME, nworld=2, seed=[7, 9])
    np.testing.assert_array_equal(a.particles[0], b.particles[0])
    assert not np.array_equal(a.particles[1], b.particles[1])
    b.reset([1], seeds=[0, 11])                     # re-seeding world 1 leaves world 0 alone
    np.testing.assert_array_equal(a.particles[0], b.particles[0])


def test_fading_memory_and_prior_particles_recover_from_a_wrong_mode():
    """A filter that has converged on a wrong source finds the true one once the data change: with
    fading memory and light prior particles it often moves there (whether it does in one run depends
    on its resampling draws: 56-75% of 32 seeds), while the plain Bayes filter never does."""
    wind = np.array([[1.5, 0.0, 0.0]])
    model = ForwardModel(PLUME)
    wrong, true = np.array([[60.0, 30.0, 4.0]]), np.array([[160.0, 90.0, 4.0]])

    def survey(src):
        return [np.array([[src[0, 0] + s, src[0, 1] + c, 5.0]]) for s in (8.0, 16.0, 30.0)
                for c in np.linspace(-12, 12, 9)]

    def final_error(cfg, seed):
        pf = ParticleFilter(cfg, PLUME, 1, seed=seed)
        for _ in range(3):                                  # converge on the wrong source first
            for r in survey(wrong):
                pf.update(model.at(r[:, None], wind, wrong)[:, 0] + SENSOR.bias, r, wind)
        assert np.linalg.norm(pf.estimate - wrong) < 5.0
        for _ in range(12):                                 # then the plume comes from elsewhere
            for r in survey(true) + survey(wrong):
                pf.update(model.at(r[:, None], wind, true)[:, 0] + SENSOR.bias, r, wind)
        return float(np.linalg.norm(pf.estimate - true))

    plain = ParticleFilterConfig(forgetting=1.0, prior_fraction=0.0, anchor_fraction=0.0)
    assert all(final_error(plain, seed) > 50.0 for seed in range(2))
    recovered = sum(final_error(ParticleFilterConfig(), seed) < 5.0 for seed in range(8))
    assert recovered >= 3, recovered


@pytest.mark.parametrize("filter_class", [ParticleFilter, DeviceParticleFilter])
def test_anchor_particles_are_drawn_around_the_anchor_with_little_mass(filter_class):
    cfg = ParticleFilterConfig(particles=1000, prior_fraction=0.05, anchor_fraction=0.1, anchor_std=2.0)
    pf = filter_class(cfg, PLUME, nworld=2, seed=9)
    anchor = np.array([[120.0, 70.0, 6.0], [np.nan, np.nan, np.nan]])
    pf._resample(np.array([0, 1]), anchor)
    near = np.linalg.norm(pf.particles - anchor[0], axis=2) < 4 * 2.0 * np.sqrt(3)
    assert near[0, 850:950].all()                          # world 0: the anchor block sits at the anchor
    assert near[1, 850:950].mean() < 0.05                  # world 1 has no anchor: prior draws instead
    assert pf.weights[:, 850:].sum(axis=1) == pytest.approx([cfg.prior_mass] * 2)
    assert pf.weights.sum(axis=1) == pytest.approx([1.0, 1.0])
