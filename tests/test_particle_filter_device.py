"""The particle filter on the forward model's device (particle_filter_device.py): the numpy filter's
weights for the same ensembles, its particles for the same draws, its recovery of a source, the W1
shift of Eq. (r_emd), resampling, and streams that are the worlds' own (its anchor particles are
tested with the numpy filter's, test_particle_filter.py)."""
import numpy as np
import pytest
import torch

from gsl_mujoco.config import ConfigError, ForwardConfig, ParticleFilterConfig, PlumeConfig, SensorConfig
from gsl_mujoco.estimation.forward import ForwardModel
from gsl_mujoco.estimation.particle_filter import ParticleFilter
from gsl_mujoco.estimation.particle_filter_device import (PARTICLE_LANES, DeviceParticleFilter, merged_w1,
                                                          systematic_resample_torch)
from gsl_mujoco.rewards import posterior_shift, wasserstein1_weighted
from test_particle_filter import lawnmower

PLUME, SENSOR, WARP = PlumeConfig(), SensorConfig(), ForwardConfig(backend="warp")
SRC = np.array([[100.0, 60.0, 4.0], [180.0, 40.0, 9.0]])
WIND = np.array([[1.5, 0.4, 0.0], [-1.0, 1.2, 0.0]])


def measurements(noise=0.0, seed=0):
    """(y, r) along a lawnmower downwind of SRC in WIND."""
    rng, model = np.random.default_rng(seed), ForwardModel(PLUME)
    for r in lawnmower(SRC, WIND):
        yield model.at(r[:, None], WIND, SRC)[:, 0] + SENSOR.bias + noise * rng.normal(size=len(SRC)), r


def test_updates_give_the_numpy_filters_weights_for_the_same_ensembles():
    """Eq. (pf_update) on the device: the weights, estimate, entropy and ESS of the numpy filter (with
    the same float32 forward kernel) to float64 round-off, through fading memory and a masked world;
    the estimate and entropy read back after every update (they are read once per change)."""
    cfg = ParticleFilterConfig(particles=700, ess_threshold=0.0)          # no resampling: same ensembles
    host = ParticleFilter(cfg, PLUME, 2, seed=3, forward_cfg=WARP)
    dev = DeviceParticleFilter(cfg, PLUME, 2, seed=5)
    dev._particles[:] = torch.as_tensor(host.particles)
    for step, (y, r) in enumerate(measurements(SENSOR.noise_std)):
        mask = np.array([True, step % 3 != 0])
        host.update(y, r, WIND, mask)
        dev.update(y, r, WIND, mask)
        np.testing.assert_allclose(dev.estimate, host.estimate, rtol=1e-12)
        np.testing.assert_allclose(dev.entropy, host.entropy, rtol=1e-9, atol=1e-12)   # nats
    assert host.entropy.max() < np.log(700) - 1.0                        # the weights moved a lot
    np.testing.assert_allclose(dev.weights, host.weights, rtol=1e-9, atol=1e-300)
    np.testing.assert_allclose(dev.ess, host.ess, rtol=1e-9)
    dev.reset([1])                                                       # back to the prior's moments
    assert np.isclose(dev.entropy[1], np.log(700)) and np.isclose(dev.entropy[0], host.entropy[0])


def test_concentrates_on_the_true_source():
    """Over six seeds (the outcome of one run depends on its draws, as with the numpy filter):
    every posterior mean within 10 m, their median within 2 m."""
    errors = []
    for seed in range(6):
        pf = DeviceParticleFilter(ParticleFilterConfig(particles=3000), PLUME, nworld=2, seed=seed)
        err0, resampled = np.linalg.norm(pf.estimate - SRC, axis=1), 0
        for y, r in measurements(SENSOR.noise_std):
            pf.update(y, r, WIND)
            resampled += pf.resampled
        errors.append(np.linalg.norm(pf.estimate - SRC, axis=1))
        assert np.all(errors[-1] < err0) and np.all(resampled > 0)
        assert np.all(pf.spatial_entropy < np.log(32 * 16 * 4) - 4.0)
        assert np.all(pf.particles >= pf.bounds[:, 0]) and np.all(pf.particles <= pf.bounds[:, 1])
        np.testing.assert_allclose(pf.weights.sum(axis=1), 1.0)
    print("device PF posterior-mean errors [m]:", np.round(errors, 2).tolist())
    assert np.max(errors) < 10.0 and np.median(errors) < 2.0


class NumpyDraws:
    """Streams that hand out one numpy Generator's numbers in the order the numpy filter draws them
    (one world)."""

    def __init__(self, seed):
        self.rng = np.random.default_rng(seed)

    def uniform(self, rows, m):
        return torch.as_tensor(self.rng.random((len(rows), m)))

    def normal(self, rows, m):
        return torch.as_tensor(self.rng.standard_normal((len(rows), m)))

    def draws(self, rows, *kinds):
        return [getattr(self, kind)(rows, m) for kind, m in kinds]


def test_with_numpys_draws_a_resampling_gives_the_numpy_filters_particles():
    """Systematic resampling, jitter, clipping and the defensive particles around an anchor: the
    numpy filter's ensemble when both use the same random numbers."""
    cfg = ParticleFilterConfig(particles=500, ess_threshold=1.0)          # resample at every update
    host = ParticleFilter(cfg, PLUME, 1, seed=11, forward_cfg=WARP)
    dev = DeviceParticleFilter(cfg, PLUME, 1)
    dev._particles[:] = torch.as_tensor(host.particles)
    dev.streams = NumpyDraws(11)
    host.rngs = [NumpyDraws(11).rng]
    anchor = np.array([[110.0, 62.0, 5.0]])
    for step, (y, r) in zip(range(12), measurements(SENSOR.noise_std)):
        host.update(y[:1], r[:1], WIND[:1], anchor=anchor)
        dev.update(y[:1], r[:1], WIND[:1], anchor=anchor)
        assert host.resampled[0] and dev.resampled[0]
        np.testing.assert_allclose(dev.particles, host.particles, rtol=1e-12, atol=1e-9)
        np.testing.assert_allclose(dev.weights, host.weights, rtol=1e-12)


def test_posterior_shift_is_the_w1_of_the_host_reward():
    """Delta W1 on the device equals rewards.posterior_shift of the same clouds, across resamplings
    (moved particles: the merged clouds), plain updates (the same support: the cached sort, refreshed
    after each resampling) and resets (no shift), for any order of the worlds asked."""
    pf = DeviceParticleFilter(ParticleFilterConfig(particles=400), PLUME, nworld=2, seed=2)
    kinds = set()
    for step, (y, r) in enumerate(measurements(SENSOR.noise_std)):
        if step == 40:
            pf.reset([1])
            np.testing.assert_array_equal(pf.posterior_shift([1]), [0.0])
        pf.update(y, r, WIND)
        rows = [1, 0] if step % 2 else [0, 1]
        got = pf.posterior_shift(rows)
        before = pf._particles_before.cpu().numpy(), pf._weights_before.cpu().numpy()
        want = posterior_shift(*before, pf.particles, pf.weights, moved=pf.resampled)
        np.testing.assert_allclose(got, want[rows], rtol=1e-9, atol=1e-12)
        kinds.add(tuple(pf.resampled[rows]))
    assert {(True, False), (False, True), (False, False)} <= kinds


def test_merged_w1_of_unequal_clouds():
    rng = np.random.default_rng(0)
    xa, xb = rng.normal(size=(3, 50, 3)), rng.normal(2.0, 1.0, size=(3, 70, 3))
    wa, wb = rng.random((3, 50)), rng.random((3, 70))
    want = sum(wasserstein1_weighted(xa[..., d], wa, xb[..., d], wb) for d in range(3))
    got = merged_w1(*(torch.as_tensor(a) for a in (xa, wa, xb, wb))).numpy()
    np.testing.assert_allclose(got, want, rtol=1e-12)


def test_systematic_resampling_counts():
    rng = np.random.default_rng(1)
    w = torch.as_tensor(rng.random((3, 1000)))
    w /= w.sum(dim=1, keepdim=True)
    idx = systematic_resample_torch(w, torch.as_tensor(rng.random(3))).numpy()
    counts = np.stack([np.bincount(i, minlength=1000) for i in idx])
    assert np.all(np.abs(counts - 1000 * w.numpy()) < 1.0 + 1e-9)       # each count is floor or ceil of N w
    one = torch.tensor([[0.0, 0.0, 1.0, 0.0]])
    np.testing.assert_array_equal(systematic_resample_torch(one, torch.tensor([0.7])).numpy(), [[2, 2, 2, 2]])


def test_a_world_runs_the_same_whatever_the_others_do():
    """A world's ensemble depends on its own seed and data only: not on the other worlds' seeds, nor
    on which worlds update with it; the same seeds give the same bits; re-seeding restarts a world."""
    cfg = ParticleFilterConfig(particles=300)
    runs = []
    for seeds, masks in (([4, 5], None), ([4, 6], None), ([4, 5], [True, False])):
        pf = DeviceParticleFilter(cfg, PLUME, 2, seed=seeds)
        for y, r in measurements(SENSOR.noise_std):
            pf.update(y, r, WIND, None if masks is None else np.array(masks))
        runs.append(pf.particles)
    again = DeviceParticleFilter(cfg, PLUME, 2, seed=[4, 5])
    for y, r in measurements(SENSOR.noise_std):
        again.update(y, r, WIND)
    np.testing.assert_array_equal(again.particles, runs[0])
    np.testing.assert_array_equal(runs[1][0], runs[0][0])
    np.testing.assert_array_equal(runs[2][0], runs[0][0])
    assert not np.array_equal(runs[1][1], runs[0][1])
    start = DeviceParticleFilter(cfg, PLUME, 2, seed=[4, 5]).particles
    again.reset([1], seeds=[0, 5])
    np.testing.assert_array_equal(again.particles[1], start[1])


def test_a_card_s_lanes_weigh_resample_and_sum_as_one_lane():
    """The weighing, resampling and moment kernels with a card's block of PARTICLE_LANES lanes a world
    (run on the CPU, whose Warp blocks honour block_dim): one lane's weights to float64 round-off and
    the same resamplings, hence the same particles to round-off of the jitter's spread, through a run
    that resamples often; the estimate and entropy those of the weights and particles."""
    cfg = ParticleFilterConfig(particles=700)
    filters = [DeviceParticleFilter(cfg, PLUME, 2, seed=7) for _ in range(2)]
    filters[1]._lanes = PARTICLE_LANES
    resampled = 0
    for y, r in measurements(SENSOR.noise_std, seed=2):
        for pf in filters:
            pf.update(y, r, WIND)
        np.testing.assert_array_equal(filters[1].resampled, filters[0].resampled)
        np.testing.assert_allclose(filters[1].weights, filters[0].weights, rtol=1e-12, atol=1e-300)
        resampled += int(filters[0].resampled.sum())
        for pf in filters:
            w, x = pf.weights, pf.particles
            np.testing.assert_allclose(pf.estimate, np.einsum("wn,wnc->wc", w, x), rtol=1e-12)
            np.testing.assert_allclose(pf.entropy, -np.sum(w * np.log(np.where(w > 0, w, 1.0)), axis=1),
                                       rtol=1e-12, atol=1e-12)
    assert resampled >= 10
    np.testing.assert_allclose(filters[1].particles, filters[0].particles, rtol=1e-12)


def test_needs_the_warp_backend():
    with pytest.raises(ConfigError, match="forward.backend 'warp'"):
        DeviceParticleFilter(ParticleFilterConfig(), PLUME, forward_cfg=ForwardConfig())
