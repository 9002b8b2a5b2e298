"""WindField (paper Sec. II-A): projection, boundary conditions, forcing, seeds, input errors."""
import math

import numpy as np
import pytest

from gsl_mujoco.config import ConfigError, PlumeConfig
from gsl_mujoco.plume.wind import WindField

GRID = (32, 16, 16)                                   # h = 8 m on the default 256 x 128 x 128 m domain
SPHERES = np.array([[[103.0, 61.0, 33.0, 20.0], [190.0, 90.0, 14.0, 12.0]]])
CALM = dict(ou_sigma_uv=0.0, ou_sigma_w=0.0)          # no gusts: the OU mean stays at its target


def make(nworld=1, **kw):
    return WindField(PlumeConfig(grid=GRID, **kw), nworld=nworld)


def fluid_rms(field, solid):
    return float(np.sqrt(np.mean(field[solid == 0] ** 2)))


def test_attributes_and_timings():
    wf = WindField(PlumeConfig(grid=GRID), nworld=2, profile=True)
    wf.reset([1, 2], np.repeat(SPHERES, 2, axis=0), [2, 1])
    nx, ny, nz = GRID
    assert wf.velocity.shape == (2, nx, ny, nz) and wf.pressure.shape == (2, nx, ny, nz)
    assert wf.solid.shape == (2, nx, ny, nz) and wf.obstacles.shape == (2, wf.cfg.max_obstacles)
    assert wf.obstacle_counts.numpy().tolist() == [2, 1]
    assert tuple(wf.h) == pytest.approx((8.0, 8.0, 8.0))
    assert wf.solid.numpy()[0].sum() > wf.solid.numpy()[1].sum() > 0   # world 1 has one sphere only
    wf.step()
    assert set(wf.last_timings) == {"advection", "forcing", "projection", "total"}
    assert all(v >= 0.0 for v in wf.last_timings.values())
    assert wf.mean_wind().shape == (2, 3) and wf.divergence().shape == (2, nx, ny, nz)


def test_projection_removes_divergence_around_obstacles():
    raw = make(sor_iterations=0)                      # no solve: p = 0, the forced field as it is
    raw.reset([4], SPHERES, [2], direction=[0.3])
    wf = make()
    wf.reset([4], SPHERES, [2], direction=[0.3])
    solid = wf.solid.numpy()
    before = fluid_rms(raw.divergence(), solid)
    after = fluid_rms(wf.divergence(), solid)
    assert before > 1e-3                              # the obstacles make the forced field divergent
    assert before / after > 1000.0                    # measured 1.3e6 (Rhie-Chow flux divergence)
    # the diagnostic is the Poisson residual of the last solve
    assert after == pytest.approx(wf.pressure_residual()[0], rel=1e-3)
    # the plain face means of the cell velocities improve too (checkerboard modes are not seen by L)
    assert before / fluid_rms(wf.divergence(rhie_chow=False), solid) > 10.0  # measured 17.9
    for _ in range(5):
        wf.step()
    assert before / fluid_rms(wf.divergence(), solid) > 1000.0             # measured 9.8e3


def test_serial_cpu_solver_equals_red_black_sweeps():
    """The CPU path (advection and projection of a world as native loops, advection_cpu.py and
    projection_cpu.py) does exactly the
    updates of the GPU path (one launch per kernel and SOR colour): a whole step on an odd grid with
    obstacles that cut the rows the vector loops run over, then the SOR alone from a zero and from a
    warm pressure, which reduces the Poisson residual."""
    cpu, gpu = (WindField(PlumeConfig(grid=(15, 11, 9)), nworld=2, layout=layout) for layout in ("cpu", "gpu"))
    spheres = np.array([[[40.0, 60.0, 30.0, 25.0], [200.0, 20.0, 10.0, 18.0]]])
    for wf in (cpu, gpu):
        wf.reset([1, 2], np.repeat(spheres, 2, axis=0), [2, 1])
        wf.step()
    assert np.array_equal(cpu._rhs.numpy(), gpu._rhs.numpy())                  # divergence
    assert np.array_equal(cpu.velocity.numpy(), gpu.velocity.numpy())          # and the whole step
    warm = cpu.pressure.numpy()
    assert np.abs(warm).max() > 0
    for start in (np.zeros_like(warm), warm):
        cpu.pressure.assign(start)
        gpu.pressure.assign(start)
        before = cpu.pressure_residual()
        cpu._sor_solve(7)
        gpu._sor_solve(7)
        assert np.array_equal(cpu.pressure.numpy(), gpu.pressure.numpy())
        assert np.all(cpu.pressure_residual() < before)
    with pytest.raises(ConfigError, match="layout = 'cpu-ish' is not one of"):
        WindField(PlumeConfig(grid=GRID), layout="cpu-ish")


@pytest.mark.parametrize("viscosity", [0.0, 5.0], ids=["inviscid", "viscous"])
@pytest.mark.parametrize("order", [1, 2], ids=["euler", "rk2"])
def test_gpu_launch_layout_gives_the_cpu_result(order, viscosity):
    """The GPU layout (one cell per thread, a world's SOR solved by a block of threads that wait for
    each other between half-sweeps; without viscosity the advection and the forcing in one pass),
    run on the CPU (the block's threads as fibers), gives bit-identical fields to the CPU layout
    (columns per thread, native advection and projection), with either backtrace of the advection,
    with and without viscosity, and with fewer threads per block than a colour has groups (each
    thread sweeps several) or as many."""
    fields = []
    for layout, block in (("cpu", 1024), ("gpu", 1024), ("gpu", 96)):
        wf = WindField(PlumeConfig(grid=GRID, viscosity=viscosity, advection_order=order), nworld=2, layout=layout,
                       sor_block_threads=block)
        wf.reset([3, 4], np.repeat(SPHERES, 2, axis=0), [2, 2])
        for _ in range(3):
            wf.step()
        fields.append((wf.velocity.numpy(), wf.pressure.numpy()))
    assert np.abs(fields[0][0]).max() > 0.5                          # a wind that moves
    for velocity, pressure in fields[1:]:
        assert np.array_equal(fields[0][0], velocity) and np.array_equal(fields[0][1], pressure)
    with pytest.raises(ConfigError, match=r"sor_block_threads = 2048 is outside the allowed range \[32, 1024\]"):
        WindField(PlumeConfig(grid=GRID), sor_block_threads=2048)
    with pytest.raises(ConfigError, match="sor_block_threads = 100 must be a multiple of 32"):
        WindField(PlumeConfig(grid=GRID), sor_block_threads=100)
    with pytest.raises(ConfigError, match=r"sor_cluster_blocks = 16 is outside the allowed range \[1, 8\]"):
        WindField(PlumeConfig(grid=GRID), sor_cluster_blocks=16)
    assert WindField(PlumeConfig(grid=GRID), layout="gpu").sor_cluster_blocks == 1    # no clusters on the CPU


def test_no_mean_flow_into_obstacles():
    """Zero velocity in obstacle cells; the mean normal velocity on the fluid cells next to the
    sphere is ~0 relative to the free stream, while without projection flow piles into it."""
    sphere = SPHERES[:, :1]
    centre = sphere[0, 0, :3]
    cfg = dict(CALM)
    means = {}
    for sor in (0, 25):
        wf = make(sor_iterations=sor, **cfg)
        wf.reset([0], sphere, [1], mean_speed=[2.0], direction=[0.2])
        for _ in range(30):
            wf.step()
        u = wf.velocity.numpy()[0]
        solid = wf.solid.numpy()[0].astype(bool)
        assert np.all(u[solid] == 0.0)
        near = np.zeros_like(solid)
        for axis in range(3):
            for shift in (1, -1):
                near |= np.roll(solid, shift, axis=axis)
        near &= ~solid
        x = (np.stack(np.nonzero(near), axis=1) + 0.5) * 8.0
        normal = (x - centre) / np.linalg.norm(x - centre, axis=1, keepdims=True)
        means[sor] = float(np.mean(np.sum(u[near] * normal, axis=1)))
    free_stream = 2.0 * (centre[2] / 10.0) ** 0.25
    assert abs(means[25]) < 0.03 * free_stream        # measured +0.013 free_stream
    assert means[0] < -0.03 * free_stream             # measured -0.056 free_stream: the test can tell


def test_power_law_profile_and_ground_drag_without_obstacles():
    """No obstacles, no gusts: u(z) = (z/z_ref)^alpha U above the drag layer; in it, per step
    u <- g (u + r (U - u)), so u_N = u* + (U - u*) (g (1 - r))^N with u* = g r U / (1 - g (1 - r));
    w = 0 everywhere, ground included."""
    wf = make(**CALM)
    cfg = wf.cfg
    speed, phi, dt, steps = 2.0, 0.7, 0.1, 60
    wf.reset([9], np.zeros((1, 0, 4)), [0], mean_speed=[speed], direction=[phi])
    for _ in range(steps):
        wf.step(dt)
    u = wf.velocity.numpy()[0]
    k = np.arange(GRID[2])
    U = speed * (((k + 0.5) * 8.0) / cfg.reference_height) ** cfg.shear_exponent
    n = cfg.ground_drag_cells
    g = np.where(k < n, 1.0 - cfg.ground_drag * (1.0 - k / n), 1.0)
    r = -math.expm1(-dt / cfg.forcing_timescale)
    steady = g * r * U / (1.0 - g * (1.0 - r))
    expected = steady + (U - steady) * (g * (1.0 - r)) ** steps
    for k in (0, 1, 2, 3, 6, 15):
        assert np.allclose(u[:, :, k, 0], expected[k] * math.cos(phi), rtol=1e-4)
        assert np.allclose(u[:, :, k, 1], expected[k] * math.sin(phi), rtol=1e-4)
    assert expected[0] < 0.6 * U[0]                   # the drag acts on the lowest cell
    assert np.abs(u[..., 2]).max() < 1e-5             # float rounding of the interpolation only
    assert np.allclose(wf.mean_wind(), [[speed * math.cos(phi), speed * math.sin(phi), 0.0]], atol=1e-6)


def test_same_seed_same_wind_different_seed_different_wind():
    def run(seed):
        wf = make()
        wf.reset([seed], SPHERES, [2])
        for _ in range(10):
            wf.step()
        return wf.velocity.numpy(), wf.mean_wind()

    (u1, m1), (u2, m2), (u3, m3) = run(5), run(5), run(6)
    assert np.array_equal(u1, u2) and np.array_equal(m1, m2)
    assert not np.allclose(m1, m3) and np.abs(u1 - u3).max() > 0.1   # other direction and gusts


def test_worlds_are_independent():
    obstacles = np.repeat(SPHERES, 2, axis=0)
    out = []
    for seeds in ([1, 2], [1, 3]):
        wf = make(nworld=2)
        wf.reset(seeds, obstacles, [2, 1], mean_speed=[1.5, 2.5], direction=[0.1, 2.0])
        for _ in range(8):
            wf.step()
        out.append((wf.velocity.numpy(), wf.mean_wind()))
    single = make(nworld=1)
    single.reset([1], SPHERES, [2], mean_speed=[1.5], direction=[0.1])
    for _ in range(8):
        single.step()
    (ua, ma), (ub, mb) = out
    assert np.array_equal(ua[0], ub[0]) and np.array_equal(ma[0], mb[0])
    assert not np.allclose(ma[1], mb[1]) and not np.array_equal(ua[1], ub[1])
    assert np.array_equal(ua[0], single.velocity.numpy()[0])          # batching changes nothing


def test_ou_mean_wind_statistics():
    """Across many worlds the OU mean wind has the exact mean and variance of the process."""
    kappa, sigma, kappa_w, sigma_w, dt, steps = 0.5, 0.3, 1.0, 0.1, 0.1, 40
    cfg = PlumeConfig(grid=(4, 4, 4), ou_kappa_uv=kappa, ou_sigma_uv=sigma, ou_kappa_w=kappa_w,
                      ou_sigma_w=sigma_w, sor_iterations=1)
    W = 400
    wf = WindField(cfg, nworld=W)
    wf.reset(np.arange(W), np.zeros((W, 0, 4)), np.zeros(W, int), mean_speed=np.full(W, 2.0),
             direction=np.zeros(W))
    for _ in range(steps):
        wf.step(dt)
    m = wf.mean_wind()
    t = steps * dt
    for c, (k, s, mu) in enumerate(((kappa, sigma, 2.0), (kappa, sigma, 0.0), (kappa_w, sigma_w, 0.0))):
        var = s * s * (1.0 - math.exp(-2.0 * k * t)) / (2.0 * k)
        assert abs(m[:, c].mean() - mu) < 4.0 * math.sqrt(var / W)
        assert m[:, c].var() == pytest.approx(var, rel=0.25)


def test_random_direction_from_seed():
    wf = make(nworld=3)
    wf.reset([11, 11, 12], np.zeros((3, 0, 4)), [0, 0, 0])
    m = wf.mean_wind()
    assert np.allclose(np.linalg.norm(m[:, :2], axis=1), wf.cfg.mean_wind_speed)
    assert np.allclose(m[0], m[1]) and not np.allclose(m[0], m[2])
    fixed = WindField(PlumeConfig(grid=GRID, wind_direction_deg=90.0))
    fixed.reset([11], np.zeros((1, 0, 4)), [0])
    assert np.allclose(fixed.mean_wind(), [[0.0, fixed.cfg.mean_wind_speed, 0.0]], atol=1e-6)


def test_viscosity_matches_jacobi_reference():
    """A horizontal wind varying with z only diffuses vertically: the field equals a 1-D numpy
    replay of the implicit step's Jacobi sweeps (u, v mirrored at the ground, zero gradient on
    top); forcing, drag and projection leave it alone here (T_f huge, no drag, no divergence)."""
    from gsl_mujoco.plume.wind import VISCOSITY_JACOBI_SWEEPS
    nu, dt, steps, phi = 20.0, 0.1, 10, 0.4
    wf = make(viscosity=nu, forcing_timescale=1e9, ground_drag=0.0, **CALM)
    wf.reset([2], np.zeros((1, 0, 4)), [0], mean_speed=[2.0], direction=[phi])
    u = wf.velocity.numpy()[0, 0, 0, :, :2].astype(float)           # (nz, 2) horizontal wind
    for _ in range(steps):
        wf.step(dt)
    a = nu * dt / 64.0                                    # nu dt / h^2, h = 8 m on every axis
    ref = u.copy()
    for _ in range(steps):
        u0 = ref.copy()
        for _ in range(VISCOSITY_JACOBI_SWEEPS):
            below = np.concatenate([ref[:1], ref[:-1]])
            above = np.concatenate([ref[1:], ref[-1:]])
            ref = (u0 + a * (4.0 * ref + below + above)) / (1.0 + 6.0 * a)
    got = wf.velocity.numpy()[0]
    assert np.abs(ref - u).max() > 1e-2                   # the diffusion is visible
    assert np.allclose(got[..., :2], ref, rtol=1e-4, atol=1e-5)
    assert np.abs(got[..., 2]).max() < 1e-5


@pytest.mark.parametrize("call, field", [
    (lambda wf: wf.reset([1, 2], SPHERES, [2]), "seeds"),
    (lambda wf: wf.reset([1.5], SPHERES, [2]), "seeds"),
    (lambda wf: wf.reset([1], SPHERES[0], [2]), "obstacles"),
    (lambda wf: wf.reset([1], np.zeros((1, 9, 4)) + [10, 10, 10, 1], [9]), "max_obstacles"),
    (lambda wf: wf.reset([1], np.zeros((1, 8, 4)) + [10, 10, 10, 1], [9]), "counts[0]"),
    (lambda wf: wf.reset([1], SPHERES, [[2]]), "counts"),
    (lambda wf: wf.reset([1], [[[300.0, 60.0, 30.0, 5.0]]], [1]), "obstacles[0][0].centre[0]"),
    (lambda wf: wf.reset([1], [[[30.0, 60.0, 30.0, -5.0]]], [1]), "obstacles[0][0].radius"),
    (lambda wf: wf.reset([1], SPHERES, [2], mean_speed=[-1.0]), "mean_speed[0]"),
    (lambda wf: wf.reset([1], SPHERES, [2], direction=[0.1, 0.2]), "direction"),
    (lambda wf: wf.reset([1], SPHERES, [2], direction=[np.nan]), "direction"),
])
def test_bad_inputs_name_the_field(call, field):
    wf = make()
    with pytest.raises(ConfigError, match=field.replace("[", r"\[").replace("]", r"\]")):
        call(wf)


def test_bad_construction_and_step():
    with pytest.raises(ConfigError, match="nworld"):
        WindField(PlumeConfig(grid=GRID), nworld=0)
    with pytest.raises(ConfigError, match="device"):
        WindField(PlumeConfig(grid=GRID), device="tpu")
    wf = make()
    with pytest.raises(RuntimeError, match="reset"):
        wf.step()
    wf.reset([1], SPHERES, [2])
    with pytest.raises(ConfigError, match="dt"):
        wf.step(0.0)
