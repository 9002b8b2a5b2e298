"""Phase 0 search (Sec. IV-B, Algorithm 1): perimeter sweep and wind-biased Levy flights."""
import dataclasses

import numpy as np
import pytest
from scipy import special, stats

from gsl_mujoco.config import ConfigError, SearchConfig
from gsl_mujoco.planning.search import LEVY, SWEEP, Phase0Search, levy_cdf, levy_lengths

CFG = SearchConfig()
LEVY_ONLY = dataclasses.replace(CFG, perimeter_sweep=False)
WIND = np.array([1.5, 0.0, 0.0])                      # blows along +x: upwind is heading pi


def _fly(search, r, wind, steps):
    """Kinematic flight r += v dt; returns positions (steps+1, W, 3) and velocities (steps, W, 3)."""
    rs, vs = [r.copy()], []
    for _ in range(steps):
        v = search.velocity(r, np.broadcast_to(wind, r.shape))
        r = r + v * search.cfg.dt
        rs.append(r.copy())
        vs.append(v)
    return np.array(rs), np.array(vs)


def test_sweep_visits_corners_in_order_then_starts_levy():
    r0 = np.array([[20.0, 20.0, 10.0], [230.0, 100.0, 50.0], [60.0, 110.0, 30.0]])
    search = Phase0Search(CFG, nworld=3, seed=1)
    search.reset(r0)
    lo, hi = CFG.inset, (256 - CFG.inset, 128 - CFG.inset)
    corners = np.array([[lo, lo], [hi[0], lo], hi, [lo, hi[1]]])
    expect_start = [0, 2, 3]                                  # nearest corner to each start
    r = r0.copy()
    visits = [[] for _ in range(3)]
    last = search.waypoint.copy()
    for _ in range(2000):
        v = search.velocity(r, np.tile(WIND, (3, 1)))
        assert np.all(np.linalg.norm(v, axis=1) <= CFG.v_max + 1e-9)
        for w in np.flatnonzero(search.waypoint != last):
            visits[w].append(r[w].copy())                      # position when the corner counts as reached
        last = search.waypoint.copy()
        r = r + v * CFG.dt
        if np.all(search.phase == LEVY):
            break
    assert np.all(search.phase == LEVY)
    for w in range(3):
        order = (expect_start[w] + np.arange(5)) % 4           # counter-clockwise and back to the start
        p = np.array(visits[w])
        assert p.shape == (5, 3)
        np.testing.assert_allclose(p[:, :2], corners[order], atol=CFG.v_max * CFG.dt + 1e-9)
        np.testing.assert_allclose(p[:, 2], CFG.altitude, atol=CFG.v_max * CFG.dt + 1e-9)


def test_levy_lengths_follow_truncated_power_law():
    rng = np.random.default_rng(7)
    for mu in (1.5, 2.0, 3.0):
        x = levy_lengths(rng, 20000, mu, 10.0, 100.0)
        assert x.min() >= 10.0 and x.max() <= 100.0
        assert stats.kstest(x, lambda l: levy_cdf(l, mu, 10.0, 100.0)).pvalue > 1e-3
        # tail exponent: the log-log slope of the density between 15 and 60 m is -mu
        h, edges = np.histogram(x, bins=np.geomspace(15, 60, 9), density=True)
        mids = np.sqrt(edges[1:] * edges[:-1])
        slope = np.polyfit(np.log(mids), np.log(h), 1)[0]
        assert slope == pytest.approx(-mu, abs=0.15)
    # the law is not uniform: a uniform sample is rejected
    u = rng.uniform(10.0, 100.0, 5000)
    assert stats.kstest(u, lambda l: levy_cdf(l, 2.0, 10.0, 100.0)).pvalue < 1e-6


def test_headings_are_biased_upwind_with_crosswind_zigzag():
    n = 4000
    search = Phase0Search(LEVY_ONLY, nworld=n, seed=3)
    r = np.tile([128.0, 64.0, CFG.altitude], (n, 1))
    search.reset(r)
    v = search.velocity(r, np.tile(WIND, (n, 1)))
    h1 = search.leg_heading.copy()
    rel = h1 - np.pi                                          # angle from upwind
    a_k = special.i1(CFG.heading_kappa) / special.i0(CFG.heading_kappa)       # E[cos] of von Mises noise
    expect = np.cos(np.radians(CFG.zigzag_deg)) * a_k
    assert np.mean(np.cos(rel)) == pytest.approx(expect, abs=0.02)
    assert abs(np.mean(np.sin(rel))) < 0.05                   # zigzag sides balanced over worlds
    # the drone flies its heading at v_max
    np.testing.assert_allclose(v[:, :2], CFG.v_max * np.stack([np.cos(h1), np.sin(h1)], 1), atol=1e-9)
    # next leg of each world: the zigzag switches side
    rs, _ = _fly(search, r, WIND, 1)
    search.leg_length[:] = 0.0                                # end every leg now
    search.velocity(rs[-1], np.tile(WIND, (n, 1)))
    rel2 = search.leg_heading - np.pi
    # rel = +-zigzag + noise, then -+zigzag + noise: E[sin rel sin rel2] = -sin^2(zigzag) A(kappa)^2
    assert np.mean(np.sin(rel) * np.sin(rel2)) == pytest.approx(-np.sin(np.radians(CFG.zigzag_deg)) ** 2 * a_k ** 2,
                                                               abs=0.03)
    # leg lengths as drawn follow the power law; flown lengths are cut at the rectangle
    assert stats.kstest(search.leg_drawn, lambda l: levy_cdf(l, CFG.levy_mu, CFG.levy_min, CFG.levy_max)).pvalue > 1e-3
    assert np.all(search.leg_length <= search.leg_drawn + 1e-12)


def test_calm_wind_gives_uniform_headings():
    n = 4000
    search = Phase0Search(LEVY_ONLY, nworld=n, seed=5)
    r = np.tile([128.0, 64.0, CFG.altitude], (n, 1))
    search.reset(r)
    search.velocity(r, np.zeros((n, 3)))
    assert stats.kstest(search.leg_heading, stats.uniform(-np.pi, 2 * np.pi).cdf).pvalue > 1e-3


def test_levy_flights_stay_in_rectangle_bounded_and_cover_legs():
    n = 16
    rng = np.random.default_rng(0)
    r0 = np.column_stack([rng.uniform(20, 236, n), rng.uniform(20, 108, n), rng.uniform(4, 60, n)])
    search = Phase0Search(LEVY_ONLY, nworld=n, seed=11)
    search.reset(r0)
    winds = np.column_stack([np.cos(np.linspace(0, 6, n)), np.sin(np.linspace(0, 6, n)), np.zeros(n)]) * 1.5
    rs, vs = _fly(search, r0, winds, 1500)
    assert np.all(np.linalg.norm(vs, axis=2) <= CFG.v_max + 1e-9)
    after = rs[60:]                                           # once at altitude
    tol = CFG.v_max * CFG.dt
    assert np.all(after[..., 0] >= CFG.inset - tol) and np.all(after[..., 0] <= 256 - CFG.inset + tol)
    assert np.all(after[..., 1] >= CFG.inset - tol) and np.all(after[..., 1] <= 128 - CFG.inset + tol)
    np.testing.assert_allclose(after[..., 2], CFG.altitude, atol=1e-6)
    assert np.all(search.legs >= 10)                          # many legs flown, none stuck
    assert np.mean(np.linalg.norm(vs[60:], axis=2) > CFG.v_max - 1e-6) > 0.8   # mostly at full speed


def test_deterministic_per_seed_and_different_across_seeds():
    r0 = np.array([[100.0, 50.0, 20.0], [30.0, 90.0, 40.0]])
    runs = []
    for seed in (4, 4, 5):
        s = Phase0Search(LEVY_ONLY, nworld=2, seed=seed)
        s.reset(r0)
        runs.append(_fly(s, r0, WIND, 400)[1])
    np.testing.assert_array_equal(runs[0], runs[1])
    assert not np.allclose(runs[0], runs[2])
    # worlds draw from their own streams; a seeded reset repeats an episode
    assert not np.allclose(runs[0][:, 0], runs[0][:, 1])
    s = Phase0Search(LEVY_ONLY, nworld=2, seed=4)
    s.reset(r0, seeds=[9, 9])
    a = _fly(s, r0, WIND, 200)[1]
    s.reset(r0, seeds=[9, 9])
    np.testing.assert_array_equal(a, _fly(s, r0, WIND, 200)[1])


def test_partial_reset_restarts_only_named_worlds():
    r0 = np.array([[100.0, 50.0, 20.0], [30.0, 90.0, 40.0]])
    s = Phase0Search(CFG, nworld=2, seed=0)
    s.reset(r0)
    rs, _ = _fly(s, r0, WIND, 50)
    wp_before = s.waypoint.copy()
    s.phase[1] = LEVY
    s.reset(rs[-1], worlds=[1])
    assert s.phase[1] == SWEEP and s.waypoint[1] == 0 and s.waypoint[0] == wp_before[0]


def test_bad_inputs_are_rejected():
    with pytest.raises(ConfigError, match="levy_mu"):
        SearchConfig(levy_mu=3.5)
    with pytest.raises(ConfigError, match="levy_max"):
        SearchConfig(levy_min=50.0, levy_max=20.0)
    with pytest.raises(ValueError, match="inset"):
        Phase0Search(SearchConfig(inset=70.0))
    s = Phase0Search(CFG, nworld=2)
    with pytest.raises(RuntimeError, match="reset"):
        s.velocity(np.zeros((2, 3)), np.zeros((2, 3)))
    s.reset(np.zeros((2, 3)))
    with pytest.raises(ValueError, match="wind"):
        s.velocity(np.zeros((2, 3)), np.zeros((3, 3)))
