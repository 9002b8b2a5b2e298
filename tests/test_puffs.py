"""Lagrangian puffs (Sec. II-B): analytic plume, mass, schedule, kernel vs reference, seeds, boundaries."""
import math

import numpy as np
import pytest

from gsl_mujoco.config import ConfigError, PlumeConfig
from gsl_mujoco.plume.puffs import PuffSet, column_density, concentration
from gsl_mujoco.plume.uniform import UniformWind

NO_OBSTACLES = np.zeros((1, 0, 4))


def make(nworld=1, speed=2.0, obstacles=None, counts=None, seeds=None, source=(20.0, 64.0, 5.0), **kw):
    kw.setdefault("puff_capacity", 64)
    cfg = PlumeConfig(grid=(8, 4, 4), **kw)
    wind = UniformWind(cfg, nworld)
    obstacles = np.zeros((nworld, 0, 4)) if obstacles is None else obstacles
    counts = np.zeros(nworld, int) if counts is None else counts
    wind.reset(np.arange(nworld), obstacles, counts, mean_speed=np.full(nworld, speed),
               direction=np.zeros(nworld))
    puffs = PuffSet(cfg, nworld)
    sources = np.tile(np.asarray(source, float), (nworld, 1))
    puffs.reset(np.arange(nworld) if seeds is None else seeds, sources)
    return cfg, wind, puffs, sources


def gaussian_plume(cfg, U, H, x, y, z):
    """Ground-reflected Gaussian plume of a continuous point source (no along-wind diffusion)."""
    K = np.asarray(cfg.eddy_diffusivity)
    sy2 = cfg.sigma0 ** 2 + 2 * K[1] * x / U
    sz2 = cfg.sigma0 ** 2 + 2 * K[2] * x / U
    return (cfg.emission_rate / (2 * np.pi * U * np.sqrt(sy2 * sz2)) * np.exp(-y ** 2 / (2 * sy2))
            * (np.exp(-(z - H) ** 2 / (2 * sz2)) + np.exp(-(z + H) ** 2 / (2 * sz2))))


def test_time_mean_matches_gaussian_plume():
    U, H, xs = 2.0, 5.0, 10.0
    cfg, wind, puffs, _ = make(speed=U, source=(xs, 64.0, H), puff_capacity=512, langevin=False,
                               buoyancy=0.0, release_jitter=0.0)
    for _ in range(int(130 / U / cfg.control_dt)):   # the plume front passes 120 m downwind
        puffs.step(cfg.control_dt, wind)
    K = np.asarray(cfg.eddy_diffusivity)
    pts = []
    for x in (20.0, 40.0, 80.0):
        sy, sz = np.sqrt(cfg.sigma0 ** 2 + 2 * K[1:] * x / U)
        pts += [(x, 0, H), (x, sy, H), (x, 0, 0), (x, 0, H + sz), (x, 2 * sy, 0)]
    pts = np.asarray(pts, float)
    mean = np.zeros(len(pts))
    for _ in range(10):
        puffs.step(cfg.control_dt, wind)
        mean += puffs.concentration((pts + [xs, 64.0, 0.0])[None])[0] / 10
    expect = gaussian_plume(cfg, U, H, *pts.T)
    np.testing.assert_allclose(mean, expect, rtol=0.05)


def test_mass_is_conserved_with_ground_image():
    cfg, wind, puffs, src = make(speed=1.0, source=(20.0, 64.0, 0.5), puff_capacity=16,
                                 stability_class="A")
    for _ in range(20):
        puffs.step(0.1, wind)
    assert puffs.released == 10
    snap = puffs.snapshot()
    assert snap["pos"][:, 2].min() < 2 * snap["sigma"][:, 2].max()   # puffs touch the ground
    h = 1.0          # midpoint sums of Gaussians with sigma >= 2 h are exact to ~1e-9
    xs = np.arange(src[0, 0] - 50, src[0, 0] + 60, h) + h / 2
    ys = np.arange(src[0, 1] - 60, src[0, 1] + 60, h) + h / 2
    zs = np.arange(0.0, 50.0, h) + h / 2
    grid = np.stack(np.meshgrid(xs, ys, zs, indexing="ij"), -1).reshape(1, -1, 3)
    total = puffs.concentration(grid).sum() * h ** 3
    released = puffs.released * cfg.emission_rate * cfg.release_interval
    assert total == pytest.approx(released, rel=2e-3)
    xy = np.stack(np.meshgrid(xs, ys, indexing="ij"), -1).reshape(-1, 2)
    col = column_density(xy, snap["pos"], snap["sigma"], snap["mass"])
    assert col.sum() * h ** 2 == pytest.approx(released, rel=1e-6)


def test_release_schedule_has_no_drift():
    cfg, wind, puffs, _ = make(puff_capacity=16)
    for _ in range(10000):                 # T = 1000 s at dt = 0.1 s
        puffs.step(0.1, wind)
    assert puffs.released == 5000 and puffs.time == 1000.0
    snap = puffs.snapshot()
    assert len(snap["age"]) == 16
    np.testing.assert_allclose(np.sort(snap["age"]), 0.2 * np.arange(16), atol=1e-4)
    assert snap["mass"].sum() == pytest.approx(16 * cfg.emission_rate * cfg.release_interval, rel=1e-6)


@pytest.mark.parametrize("dt", [0.3, 0.05, 0.5])
def test_fractional_releases_get_their_age(dt):
    U = 2.0
    cfg, wind, puffs, src = make(speed=U, puff_capacity=64, langevin=False, buoyancy=0.0, release_jitter=0.0)
    steps = int(round(3.0 / dt))
    for _ in range(steps):
        puffs.step(dt, wind)
    n = int(round(3.0 / cfg.release_interval))        # releases at 0.2, 0.4, ..., 3.0
    snap = puffs.snapshot()
    assert puffs.released == n and len(snap["age"]) == n
    order = np.argsort(snap["age"])
    np.testing.assert_allclose(snap["age"][order], 0.2 * np.arange(n), atol=1e-5)
    np.testing.assert_allclose(snap["pos"][order, 0], src[0, 0] + U * 0.2 * np.arange(n), atol=1e-4)


def test_kernel_matches_float64_reference():
    cfg, wind, puffs, src = make(nworld=2, puff_capacity=32, source=(20.0, 64.0, 1.0))
    for _ in range(50):
        puffs.step(0.1, wind)
    rng = np.random.default_rng(0)
    pts = src[:, None, :] + rng.normal(0.0, [15.0, 8.0, 4.0], (2, 500, 3)) + [10.0, 0.0, 0.0]
    pts[..., 2] = np.abs(pts[..., 2])
    got = puffs.concentration(pts)
    for w in range(2):
        s = puffs.snapshot(w)
        ref = concentration(pts[w], s["pos"], s["sigma"], s["mass"])
        assert ref.max() > 0.0
        np.testing.assert_allclose(got[w], ref, rtol=2e-5, atol=1e-9 * ref.max())


def test_reference_matches_direct_formula():
    pos, sig, m = np.array([[1.0, 2.0, 0.5]]), np.array([[2.0, 3.0, 1.5]]), np.array([0.7])
    r = np.array([[2.0, 1.0, 0.3]])
    d = r[0] - pos[0]
    gz = math.exp(-d[2] ** 2 / (2 * 1.5 ** 2)) + math.exp(-(0.3 + 0.5) ** 2 / (2 * 1.5 ** 2))
    expect = 0.7 / ((2 * math.pi) ** 1.5 * 9.0) * math.exp(-d[0] ** 2 / 8 - d[1] ** 2 / 18) * gz
    assert concentration(r, pos, sig, m)[0] == pytest.approx(expect, rel=1e-12)


def test_seeds_make_plumes_reproducible_and_independent():
    def run(seeds):
        _, wind, puffs, _ = make(nworld=len(seeds), seeds=seeds, puff_capacity=16)
        for _ in range(30):
            puffs.step(0.1, wind)
        return puffs.pos.numpy()

    a, b, c = run([5, 6, 7]), run([5, 6, 7]), run([5, 9, 7])
    np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(a[[0, 2]], c[[0, 2]])
    assert np.abs(a[1] - c[1]).max() > 0.1
    assert np.abs(a[0] - a[2]).max() > 0.1
    np.testing.assert_array_equal(run([9])[0], c[1])     # a world does not depend on the others


def test_puffs_stay_out_of_obstacles_and_ground():
    # a sphere sunk into the ground right downwind of a near-ground source, strong turbulence
    obs = np.array([[[32.0, 64.0, 2.0, 6.0], [45.0, 60.0, 8.0, 5.0]]])
    cfg, wind, puffs, _ = make(speed=3.0, obstacles=obs, counts=[2], source=(20.0, 64.0, 0.3),
                               puff_capacity=128, stability_class="A")
    on_surface = 0
    for _ in range(120):
        puffs.step(0.1, wind)
        s = puffs.snapshot()
        if len(s["age"]) == 0:
            continue
        assert s["pos"][:, 2].min() >= 0.0
        dist = np.linalg.norm(s["pos"][:, None, :] - obs[0, None, :, :3], axis=-1)
        assert (dist >= obs[0, None, :, 3]).all()
        on_surface += int((dist < obs[0, None, :, 3] * 1.01).sum())
    assert on_surface > 50                        # the projection was exercised


def test_buoyant_rise_follows_puff_age():
    H = 5.0
    cfg, wind, puffs, _ = make(speed=0.0, source=(20.0, 64.0, H), puff_capacity=64, langevin=False,
                               release_jitter=0.0)
    for _ in range(100):
        puffs.step(0.1, wind)
    s = puffs.snapshot()
    expect = cfg.buoyancy / cfg.buoyancy_decay * (1.0 - np.exp(-cfg.buoyancy_decay * s["age"]))
    assert s["age"].max() > 9.0
    np.testing.assert_allclose(s["pos"][:, 2] - H, expect, rtol=1e-3, atol=1e-4)


def test_langevin_spread_matches_ell():
    # no wind, no buoyancy, no jitter: each centroid does a random walk of variance ell^2 * age
    cfg, wind, puffs, _ = make(nworld=8, speed=0.0, puff_capacity=64, buoyancy=0.0, release_jitter=0.0,
                               source=(128.0, 64.0, 64.0))
    for _ in range(128):
        puffs.step(0.1, wind)
    pos, age = puffs.pos.numpy(), puffs.age.numpy()
    old = age > 0.05
    assert old.sum() == 8 * 63
    z = (pos[old] - [128.0, 64.0, 64.0]) / np.sqrt(np.asarray(cfg.langevin_intensity) ** 2 * age[old, None])
    assert abs((z ** 2).mean() - 1.0) < 0.15     # 1512 unit-variance samples: std of the mean 0.04
    assert abs(z.mean()) < 0.1


def test_bad_shapes_raise():
    cfg, wind, puffs, _ = make()
    with pytest.raises(ConfigError, match="sources"):
        puffs.reset([0], np.zeros((2, 3)))
    with pytest.raises(ConfigError, match="points"):
        puffs.concentration(np.zeros((1, 5, 2)))
    with pytest.raises(ConfigError, match="dt"):
        puffs.step(0.0, wind)
