"""PlumeWorld: wind + puffs + source + clock; Stage 3 OU source drift."""
import math

import numpy as np
import pytest
import warp as wp

from gsl_mujoco.config import ConfigError, PlumeConfig
from gsl_mujoco.plume.world import DRIFT_AXES, PlumeWorld, SourceDrift

SMALL = dict(domain=(64.0, 32.0, 32.0), grid=(16, 8, 8), puff_capacity=128)


def make(nworld=1, obstacles=None, counts=None, sources=None, layout=None, **kw):
    cfg = PlumeConfig(**{**SMALL, **kw})
    world = PlumeWorld(cfg, nworld, layout=layout)
    obstacles = np.zeros((nworld, 0, 4)) if obstacles is None else obstacles
    counts = np.zeros(nworld, int) if counts is None else counts
    sources = np.tile([10.0, 16.0, 2.0], (nworld, 1)) if sources is None else sources
    world.reset(np.arange(nworld) + 3, sources, obstacles, counts, mean_speed=np.full(nworld, 1.5),
                direction=np.zeros(nworld))
    return cfg, world


def test_step_clock_and_shapes():
    cfg, world = make(nworld=2)
    for _ in range(30):
        world.step()
    assert world.time == 30 * cfg.control_dt and world.steps == 30
    assert world.puffs.released == 15
    assert world.concentration(np.zeros((2, 7, 3))).shape == (2, 7)
    assert world.wind_at(np.zeros((2, 5, 3))).shape == (2, 5, 3)
    np.testing.assert_array_equal(world.seeds, [3, 4])


def test_graph_replay_on_the_cpu_equals_eager_steps_with_any_number_of_threads():
    """The fluid step replayed from Warp's CPU capture gives the eager steps' fields bit for bit,
    across a reset with new obstacles (the capture keeps the arrays, not their contents), whether the
    worlds are replayed in one thread or split over two or three (uneven shares)."""
    fields = {}
    for graph, threads in ((True, 1), (True, 2), (True, 3), (False, 1)):
        cfg = PlumeConfig(**SMALL)
        world = PlumeWorld(cfg, 5, graph=graph, threads=threads)
        assert len(world._shares) == threads
        for episode, radius in enumerate((3.0, 5.0)):
            world.reset([3 + episode, 4, 5, 6, 7], np.tile([10.0, 16.0, 2.0], (5, 1)),
                        np.array([[[30.0, 16.0, 4.0, radius]]] * 5), [1, 0, 1, 1, 0],
                        direction=[0.0, 0.4, 1.0, 2.0, 3.0])
            for _ in range(12):
                world.step()
        fields[graph, threads] = (world.wind.velocity.numpy(), world.wind.pressure.numpy(),
                                  world.puffs.pos.numpy())
        assert (world._graphs is not None) == graph
    assert np.abs(fields[False, 1][0]).max() > 0
    for key in ((True, 1), (True, 2), (True, 3)):
        for a, b in zip(fields[key], fields[False, 1]):
            np.testing.assert_array_equal(a, b)
    for bad in (0, 1.5, "2", True):
        with pytest.raises(ConfigError, match=f"threads = {bad!r} must be an integer >= 1"):
            PlumeWorld(PlumeConfig(**SMALL), 2, threads=bad)
    with pytest.raises(ConfigError, match=r"worlds\(1, 1\): need integers 0 <= lo < hi <= nworld = 2"):
        PlumeWorld(PlumeConfig(**SMALL), 2).wind.worlds(1, 1)


@pytest.mark.parametrize("layout, viscosity", [("cpu", 0.0), ("gpu", 0.0), ("gpu", 0.05)])
def test_step_async_reads_the_present_until_finish_then_equals_step_bit_for_bit(layout, viscosity):
    """While a step_async() is in flight the queries see the state from before it (wind, gas, the
    drifting source); after finish() the state is step()'s exactly; reset() waits for it. Kept as a
    copy, or by reference where the GPU layout double-buffers the velocity (no viscosity: the field a
    step starts from is never written by it)."""
    kw = dict(source_drift=True, drift_sigma=0.5, layout=layout, viscosity=viscosity)
    (_, ahead), (_, plain) = make(nworld=3, **kw), make(nworld=3, **kw)
    probe = np.random.default_rng(0).uniform([10, 12, 0], [30, 20, 5], size=(3, 9, 3))
    read = lambda w: (w.concentration(probe), w.wind_at(probe), w.source, *w.probe(probe))
    for _ in range(30):
        ahead.step()
        plain.step()
    for k in range(8):
        before = read(plain)
        ahead.step_async()
        assert ahead.in_flight and ahead.steps == plain.steps
        for a, b in zip(read(ahead), before):
            np.testing.assert_array_equal(a, b)
        plain.step()
        ahead.finish()
        assert not ahead.in_flight
        after = read(plain)
        assert not np.array_equal(after[0], before[0]) and not np.array_equal(after[2], before[2])
        for a, b in zip(read(ahead), after):
            np.testing.assert_array_equal(a, b)
    by_reference = layout == "gpu" and viscosity == 0.0
    assert ahead._kept._by_reference == by_reference and sorted(ahead._graphs) == ([0, 1] if by_reference else [0])
    ahead.step_async()
    ahead.reset([1, 2, 3], np.tile([10.0, 16.0, 2.0], (3, 1)), np.zeros((3, 0, 4)), np.zeros(3, int))
    assert not ahead.in_flight and ahead.steps == 0
    np.testing.assert_array_equal(ahead.source, np.tile([10.0, 16.0, 2.0], (3, 1)))


def test_probe_reads_concentration_and_wind_at_in_one():
    """probe() gives what concentration() and wind_at() give, bit for bit, inside and outside the
    plume and with several points per world."""
    _, world = make(nworld=2)
    for _ in range(40):
        world.step()
    points = np.random.default_rng(1).uniform([0, 0, 0], [64, 32, 32], size=(2, 17, 3))
    points[:, 0] = [12.0, 16.0, 2.0]                          # just downwind of the source
    conc, wind = world.probe(points)
    np.testing.assert_array_equal(conc, world.concentration(points))
    np.testing.assert_array_equal(wind, world.wind_at(points))
    assert conc.shape == (2, 17) and wind.shape == (2, 17, 3) and conc[:, 0].min() > 0


def test_wind_at_cell_centres_equals_field():
    cfg, world = make(nworld=2)
    world.step()
    h = np.asarray(cfg.cell_size)
    idx = np.array([[0, 0, 0], [3, 2, 1], [15, 7, 7], [8, 4, 2]])
    pts = np.broadcast_to((idx + 0.5) * h, (2, 4, 3))
    got = world.wind_at(pts)
    field = world.wind.velocity.numpy()
    for w in range(2):
        np.testing.assert_allclose(got[w], field[w, idx[:, 0], idx[:, 1], idx[:, 2]], rtol=1e-6, atol=1e-7)


def test_plume_moves_downwind_with_the_mean_wind():
    cfg, world = make(buoyancy=0.0)
    for _ in range(100):
        world.step()
    s = world.puffs.snapshot()
    old = s["age"] > 5.0
    drift = (s["pos"][old] - world.source[0]) / s["age"][old, None]
    assert drift[:, 0].mean() > 0.3                   # carried toward +x (wind blows toward phi = 0)
    assert abs(drift[:, 0].mean()) > 3 * abs(drift[:, 1].mean())


def test_fixed_source_stays_fixed():
    cfg, world = make(nworld=2, source_drift=False)
    start = world.source.copy()
    for _ in range(20):
        world.step()
    np.testing.assert_array_equal(world.source, start)


def test_releases_come_from_the_moving_source():
    cfg, world = make(source_drift=True, release_jitter=0.0, drift_sigma=2.0)
    start = world.source.copy()
    for n in range(1, 41):
        world.step()
        if n % 2 == 0:                             # a puff is born at the end of every 2nd step
            s = world.puffs.snapshot()
            newest = s["pos"][np.argmin(s["age"])]
            assert s["age"].min() == 0.0
            np.testing.assert_allclose(newest, world.source[0], atol=1e-4)
    assert np.linalg.norm(world.source - start) > 0.5


def _start_drift(cfg, seeds, home):
    drift = SourceDrift(cfg, len(seeds))
    drift.reset(seeds, home, wp.zeros((len(seeds), 1), dtype=wp.vec4, device="cpu"),
                wp.zeros(len(seeds), dtype=wp.int32, device="cpu"))
    return drift


def test_drift_stationary_std_and_axes():
    cfg = PlumeConfig(**SMALL, source_drift=True)
    n = 4000
    home = np.tile([32.0, 16.0, 3.0], (n, 1))
    drift = _start_drift(cfg, np.arange(n), home)
    drift.step(cfg.control_dt)
    one = drift.numpy() - home
    step_std = cfg.drift_sigma * math.sqrt(-math.expm1(-2 * cfg.drift_theta * 0.1) / (2 * cfg.drift_theta))
    assert one[:, :2].std() == pytest.approx(step_std, rel=0.05)
    for _ in range(1999):                          # 200 s = 6 relaxation times
        drift.step(cfg.control_dt)
    d = drift.numpy() - home
    stationary = cfg.drift_sigma / math.sqrt(2 * cfg.drift_theta)
    assert DRIFT_AXES == (1.0, 1.0, 0.0)
    np.testing.assert_allclose(d[:, :2].std(0), stationary, rtol=0.05)
    assert np.abs(d[:, :2].mean(0)).max() < 0.15
    np.testing.assert_array_equal(d[:, 2], 0.0)
    again = _start_drift(cfg, np.arange(n), home)
    other = _start_drift(cfg, np.arange(n) + n, home)
    again.step(cfg.control_dt)
    other.step(cfg.control_dt)
    np.testing.assert_array_equal(again.numpy() - home, one)
    assert np.abs(other.numpy() - home - one).max() > 0.01


def test_drift_refuses_obstacle_arrays_on_another_device():
    """Its kernel reads them where it runs (on a CUDA machine wp.zeros without a device is on the card,
    which a CPU drift would read as host memory)."""
    elsewhere = type("OnCard", (), {"device": "cuda:0"})()
    drift = SourceDrift(PlumeConfig(**SMALL, source_drift=True), 2)
    with pytest.raises(ConfigError, match="obstacles is on device 'cuda:0'; SourceDrift runs on 'cpu'"):
        drift.reset([1, 2], np.tile([10.0, 16.0, 2.0], (2, 1)), elsewhere, wp.zeros(2, dtype=wp.int32, device="cpu"))


def test_drifting_source_stays_in_domain_and_out_of_obstacles():
    obs = np.array([[[12.0, 16.0, 2.0, 4.0]]])
    cfg, world = make(obstacles=obs, counts=[1], sources=np.array([[6.5, 16.0, 1.0]]), source_drift=True,
                      drift_sigma=3.0, drift_theta=0.0)
    for _ in range(200):
        world.step()
        src = world.source[0]
        assert np.linalg.norm(src - obs[0, 0, :3]) >= obs[0, 0, 3]
        assert (src >= 0).all() and (src <= np.asarray(cfg.domain)).all()


def test_reset_rejects_bad_sources():
    cfg = PlumeConfig(**SMALL)
    world = PlumeWorld(cfg, 1)
    obs = np.array([[[20.0, 16.0, 2.0, 5.0]]])
    with pytest.raises(ConfigError, match="covers the source"):
        world.reset([0], [[21.0, 16.0, 2.0]], obs, [1])
    with pytest.raises(ConfigError, match=r"sources\[0\]\[0\]"):
        world.reset([0], [[-1.0, 16.0, 2.0]], obs, [1])
    with pytest.raises(ConfigError, match="sources"):
        world.reset([0], [[1.0, 16.0]], obs, [1])
