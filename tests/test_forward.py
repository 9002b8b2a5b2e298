"""ForwardModel: the analytic ground-reflected Gaussian plume far downwind, the puff-sum integral it
approximates, mass flux, shapes and calm wind."""
import math

import numpy as np
import pytest

from gsl_mujoco.config import ConfigError, ForwardConfig, PlumeConfig
import warp as wp

from gsl_mujoco.estimation import forward_kernels
from gsl_mujoco.estimation import forward
from gsl_mujoco.estimation.forward import ForwardModel, erf, pair_blocks, source_bounds

BACKENDS = ("numpy", "warp")


def reflected_plume(s, c, z, h, q, speed, var_c, var_z):
    """Textbook ground-reflected Gaussian plume at along-wind s, crosswind c, height z, source height h."""
    return (q / (2 * math.pi * speed * np.sqrt(var_c * var_z)) * np.exp(-c ** 2 / (2 * var_c))
            * (np.exp(-(z - h) ** 2 / (2 * var_z)) + np.exp(-(z + h) ** 2 / (2 * var_z))))


def puff_sum(model, r, u, theta, n=100000):
    """Eq. (puff_conc_final) with the image, summed over n release times (midpoint rule)."""
    a = (np.arange(n) + 0.5) * model.max_age / n
    var = model.var0 + np.asarray(model.var_rate)[None, :] * a[:, None]
    centre = theta[None, :] + u[None, :] * a[:, None]
    centre[:, 2] += model.a_b / model.c_b * (1 - np.exp(-model.c_b * a))
    g = np.exp(-(r[0] - centre[:, 0]) ** 2 / (2 * var[:, 0]) - (r[1] - centre[:, 1]) ** 2 / (2 * var[:, 1]))
    gz = np.exp(-(r[2] - centre[:, 2]) ** 2 / (2 * var[:, 2])) + np.exp(-(r[2] + centre[:, 2]) ** 2 / (2 * var[:, 2]))
    return np.sum(model.q / ((2 * math.pi) ** 1.5 * np.sqrt(var.prod(axis=1))) * g * gz) * model.max_age / n


def test_erf_matches_math_erf():
    x = np.linspace(-5, 5, 1001)
    assert np.max(np.abs(erf(x) - np.vectorize(math.erf)(x))) < 2e-7


@wp.kernel
def _erf_kernel(x: wp.array(dtype=float), out: wp.array(dtype=float)):
    i = wp.tid()
    out[i] = forward_kernels.erf_as(x[i])


def test_kernel_erf_matches_math_erf():
    x = np.linspace(-5, 5, 1001).astype(np.float32)
    out = wp.empty(x.size, dtype=float, device="cpu")
    wp.launch(_erf_kernel, dim=x.size, inputs=[wp.array(x, dtype=float, device="cpu")], outputs=[out],
              device="cpu")
    assert np.max(np.abs(out.numpy() - np.vectorize(math.erf)(x.astype(float)))) < 4e-7   # A&S in float32


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("langevin", [True, False])
@pytest.mark.parametrize("direction", ["+x", "-y"])
def test_matches_analytic_plume_downwind(langevin, direction, backend):
    cfg = PlumeConfig(buoyancy=0.0, langevin=langevin)
    model = ForwardModel(cfg, ForwardConfig(backend=backend))
    speed, theta = 2.0, np.array([60.0, 70.0, 4.0])
    along, cross, k_c = (np.array([1.0, 0, 0]), np.array([0, 1.0, 0]), 3.8) if direction == "+x" else \
        (np.array([0, -1.0, 0]), np.array([1.0, 0, 0]), 1.5)
    s = np.array([90.0, 120.0, 150.0, 180.0])[:, None] * np.ones((1, 5))
    c = np.array([-20.0, -5.0, 0.0, 8.0, 25.0])[None, :] * np.ones((4, 1))
    z = np.linspace(0.0, 30.0, 20).reshape(4, 5)
    pts = theta + s[..., None] * along + c[..., None] * cross
    pts[..., 2] = z
    got = model.at(pts.reshape(1, -1, 3), (speed * along)[None], theta[None])[0]
    # sigma^2(a) = sigma0^2 + jitter^2 + 2 K a, doubled K term with the Langevin centre spread
    a = s.ravel() / speed
    rate = 2 * (2 if langevin else 1)
    want = reflected_plume(s.ravel(), c.ravel(), z.ravel(), theta[2], cfg.emission_rate, speed,
                           2.0 ** 2 + 1.5 ** 2 + rate * k_c * a, 2.0 ** 2 + 1.5 ** 2 + rate * 1.3 * a)
    np.testing.assert_allclose(got, want, rtol=2e-3, atol=1e-12)


@pytest.mark.parametrize("backend", BACKENDS)
def test_close_to_puff_sum_downwind_with_buoyancy(backend):
    """The closed form vs a dense sum of puffs (buoyant rise on): within 3% from 50 m downwind."""
    model = ForwardModel(PlumeConfig(), ForwardConfig(backend=backend))
    theta, u = np.array([50.0, 60.0, 3.0]), np.array([1.5, 0.3, 0.0])
    pts = np.array([[100, 70, 20], [150, 70, 25], [200, 80, 20], [120, 75, 30], [110, 60, 15]], float)
    got = model.at(pts[None], u[None], theta[None])[0]
    want = np.array([puff_sum(model, p, u, theta) for p in pts])
    np.testing.assert_allclose(got, want, rtol=0.03)


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("wind", [(1.5, 0.0, 0.0), (0.0, 3.0, 0.0)])
def test_mass_flux_through_crosswind_plane_is_q(wind, backend):
    cfg = PlumeConfig()                                     # buoyancy and Langevin spread on
    model = ForwardModel(cfg, ForwardConfig(backend=backend))
    u = np.array(wind)
    speed = np.linalg.norm(u)
    along = u / speed
    cross = np.array([-along[1], along[0], 0.0])
    theta = np.array([40.0, 30.0, 6.0])
    dc, dz = 0.5, 0.5
    cc, zz = np.meshgrid(np.arange(-150, 150, dc) + dc / 2, np.arange(0, 250, dz) + dz / 2, indexing="ij")
    pts = theta + 120.0 * along + cc[..., None] * cross
    pts[..., 2] = zz
    conc = model.at(pts.reshape(1, -1, 3), u[None], theta[None])[0]
    flux = np.sum(conc * speed) * dc * dz
    assert flux == pytest.approx(cfg.emission_rate, rel=0.01)


@pytest.mark.parametrize("backend", BACKENDS)
def test_smooth_nonnegative_and_finite_everywhere(backend):
    model = ForwardModel(PlumeConfig(), ForwardConfig(backend=backend))
    rng = np.random.default_rng(0)
    theta = rng.uniform([0, 0, 0], [256, 128, 12], size=(3, 40, 3))
    pts = np.concatenate([rng.uniform([0, 0, 0], [256, 128, 60], size=(3, 50, 3)), theta[:, :5]], axis=1)
    winds = [rng.normal(0, 2, (3, 3)), np.zeros((3, 3)), rng.normal(0, 2, (3, 55, 3))]
    for wind in winds:
        c = model.predict(pts, wind, theta)
        assert c.shape == (3, 40, 55) and c.dtype == np.float64
        assert np.all(np.isfinite(c)) and np.all(c >= 0)
    # upwind of the source the concentration fades smoothly: monotone along the upwind axis, strictly
    # while above the kernels' cutoff (terms below e^-40 of their peak count 0)
    line = np.array([[60.0 - s, 60.0, 3.0] for s in np.linspace(0, 30, 31)])[None]
    c = model.at(line, np.array([[1.5, 0, 0]]), np.array([[60.0, 60.0, 3.0]]))[0]
    assert np.all(np.diff(c) <= 0) and np.all(np.diff(c)[c[1:] > 1e-18] < 0) and c[0] > 1e3 * c[-1]


@pytest.mark.parametrize("backend", BACKENDS)
def test_calm_wind_uses_the_floor_speed_along_x(backend):
    model = ForwardModel(PlumeConfig(), ForwardConfig(min_wind_speed=0.2, backend=backend))
    pts = np.array([[[70.0, 60.0, 5.0], [50.0, 65.0, 2.0]]])
    th = np.array([[60.0, 60.0, 3.0]])
    np.testing.assert_allclose(model.at(pts, np.zeros((1, 3)), th), model.at(pts, [[0.2, 0, 0]], th))
    np.testing.assert_allclose(model.at(pts, [[0.0, 0.05, 0]], th), model.at(pts, [[0.0, 0.2, 0]], th))


def test_the_warp_kernels_give_the_numpy_model():
    """Both backends evaluate the same closed form in float32: equal to ~1e-4 relative wherever the
    concentration is above the kernels' cutoff, over random sources, points (near the ground, upwind,
    far crosswind) and winds (calm ones included)."""
    rng = np.random.default_rng(5)
    theta = rng.uniform([0, 0, 0], [256, 128, 12], size=(4, 300, 3))
    pts = rng.uniform([0, 0, 0], [256, 128, 60], size=(4, 40, 3))
    wind = np.concatenate([rng.normal([1.5, 0.0, 0.0], 1.0, (3, 40, 3)), np.zeros((1, 40, 3))])
    want = ForwardModel(PlumeConfig()).predict(pts, wind, theta)
    got = ForwardModel(PlumeConfig(), ForwardConfig(backend="warp")).predict(pts, wind, theta)
    assert want.max() > 1e-3 and np.mean(want > 1e-9) > 0.05          # the plume is hit, not just tails
    np.testing.assert_allclose(got, want, rtol=2e-4, atol=1e-15)


@pytest.mark.parametrize("backend", BACKENDS)
def test_shapes_and_per_point_wind_agree(backend):
    model = ForwardModel(PlumeConfig(), ForwardConfig(backend=backend))
    rng = np.random.default_rng(1)
    pts = rng.uniform(0, 100, (2, 7, 3))
    hyp = rng.uniform(0, 100, (2, 4, 3))
    wind = rng.normal(0, 1.5, (2, 3))
    a = model.predict(pts, wind, hyp)
    b = model.predict(pts, np.repeat(wind[:, None], 7, axis=1), hyp)
    np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(model.at(pts, wind, hyp[:, 1]), a[:, 1])
    with pytest.raises(ValueError):
        model.predict(pts, wind[:, :2], hyp)


@pytest.mark.parametrize("shape, block", [((5, 3, 4), 30), ((3, 40, 7), 50), ((2, 9, 200), 64), ((4, 1, 1), 1)])
def test_pair_blocks_cover_every_pair_once(shape, block):
    hits = np.zeros(shape, int)
    for w, h in pair_blocks(*shape, block=block):
        hits[w, h] += 1
        assert hits[w, h].size <= max(block, shape[2])              # a block exceeds `block` only by < one row
    np.testing.assert_array_equal(hits, 1)


def test_the_numpy_model_by_blocks_gives_the_same_numbers(monkeypatch):
    """The numpy model runs by blocks of pairs that stay in cache; elementwise, so any blocking gives
    the very same numbers as one block."""
    rng = np.random.default_rng(2)
    pts = rng.uniform([0, 0, 0], [256, 128, 40], (3, 50, 3))
    hyp = rng.uniform([0, 0, 0], [256, 128, 12], (3, 30, 3))
    wind = rng.normal([1.5, 0.3, 0.0], 0.8, (3, 50, 3))
    model = ForwardModel(PlumeConfig())
    monkeypatch.setattr(forward, "PAIR_BLOCK", 10 ** 9)
    whole = model.predict(pts, wind, hyp)
    for block in (7, 500, 50 * 30 + 1):
        monkeypatch.setattr(forward, "PAIR_BLOCK", block)
        np.testing.assert_array_equal(model.predict(pts, wind, hyp), whole)
    assert whole.dtype == np.float64 and whole.max() > 1e-4


@pytest.mark.parametrize("plume", [PlumeConfig(), PlumeConfig(langevin=False), PlumeConfig(buoyancy_decay=0.0)],
                         ids=["default", "no-langevin", "linear-rise"])
def test_the_native_loops_give_the_numpy_formulas_bit_for_bit(plume):
    """forward_native's passes make numpy's float32 operations in numpy's order (and use numpy's
    exp), so their concentrations are the array formulas' to the last bit: random pairs, a calm and a
    near-calm wind (the floor speed), hypotheses on the sensor points, ages clipped at 0 and at A,
    blocks larger than the last (the scratch grows), inner loops over points and over hypotheses."""
    rng = np.random.default_rng(7)
    model = ForwardModel(plume)
    for W, H, N in ((5, 40, 60), (9, 50, 120), (6, 300, 1), (3, 70, 20)):    # inner loop: points, hypotheses
        pts = rng.uniform([0, 0, 0], [256, 128, 30], (W, N, 3)).astype(np.float32)
        hyp = rng.uniform([0, 0, 0], [256, 128, 12], (W, H, 3)).astype(np.float32)
        wind = rng.normal([1.0, 0.5, 0.0], 1.5, (W, N, 3)).astype(np.float32)
        wind[0, :4], wind[1, :4] = 0.0, 1e-9
        hyp[2, :3] = pts[2, :3]                                    # r = theta: dx = dy = dz = 0
        axes = lambda x: [np.ascontiguousarray(x[..., i]) for i in range(3)]
        r, u = axes(pts[:, None]), axes(model._floor_speed(wind[:, None]))
        want = model._pairs_numpy(r, u, hyp)
        got = model._pairs(r, u, hyp)
        assert got.dtype == want.dtype == np.float32 and np.all(np.isfinite(want)) and (want > 1e-6).any()
        assert (want == 0).any() and (want > 0).mean() > 0.2       # both tails and the plume are exercised
        np.testing.assert_array_equal(got.view(np.uint32), want.view(np.uint32))


def test_source_bounds():
    assert source_bounds(PlumeConfig()) == ((0.0, 256.0), (0.0, 128.0), (0.0, 12.0))
    with pytest.raises(ConfigError):
        ForwardConfig(min_wind_speed=0.0)
    with pytest.raises(ConfigError, match="backend"):
        ForwardConfig(backend="cuda")
