"""Truths of the safety layer, Eq. (rcbf_qp): barriers, minimality, feasibility, closed-loop safety."""
from __future__ import annotations

import dataclasses
import itertools

import numpy as np
import pytest
from scipy.optimize import linprog

from gsl_mujoco.config import ConfigError, RCBFConfig
from gsl_mujoco.safety import RCBF, barriers, closed_form_single, margins, qp_rows

CFG = RCBFConfig()
DOMAIN = np.array([256.0, 128.0, 128.0])
TOL = 1e-6   # constraint tolerance [m/s]: the solver runs at eps_abs = 1e-9


def rhs_of(h, grad, k, cfg=CFG):
    """Right-hand side -gamma_b h_eff + |grad| d_max of Eq. (rcbf_qp) (independent of qp_rows)."""
    return -cfg.gamma_b * (h - margins(k, cfg)) + np.linalg.norm(grad, axis=-1) * cfg.d_max


def random_scene(rng, w, k_max=5, cfg=CFG):
    """3-5 spheres (radius 5-12 m) per world in the 256x128x128 domain; positions near a sphere
    surface (half) or anywhere in x, y with z in [0, 70] (half); commands up to v_max."""
    counts = rng.integers(3, k_max + 1, size=w)
    obs = np.zeros((w, k_max, 4))
    obs[..., :3] = rng.uniform(0.0, 1.0, (w, k_max, 3)) * DOMAIN * np.array([1, 1, 0.5])
    obs[..., 3] = rng.uniform(5.0, 12.0, (w, k_max))
    obs[np.arange(k_max)[None, :] >= counts[:, None]] = np.nan   # unused slots are never read
    r = rng.uniform(0.0, 1.0, (w, 3)) * np.array([256.0, 128.0, 70.0])
    near = rng.random(w) < 0.5
    pick = rng.integers(0, 3, size=w)
    n = rng.normal(size=(w, 3))
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    o = obs[np.arange(w), pick]
    r_near = o[:, :3] + (o[:, 3:] + rng.uniform(-2.0, 6.0, (w, 1))) * n
    r[near] = r_near[near]
    u = rng.normal(size=(w, 3))
    u *= (rng.uniform(0.0, cfg.v_max, (w, 1)) / np.linalg.norm(u, axis=1, keepdims=True))
    return u, r, obs, counts


def kkt_reference(C, lo, hi, cfg=CFG):
    """Minimiser of 1/2 |u_S|^2 + M eps over l <= C x <= u by enumerating active sets (x in R^4)."""
    rows = [(C[i], lo[i]) for i in range(len(lo)) if np.isfinite(lo[i])]
    rows += [(-C[i], -hi[i]) for i in range(len(hi)) if np.isfinite(hi[i])]
    A = np.array([a for a, _ in rows])
    b = np.array([v for _, v in rows])
    H = np.diag([1.0, 1.0, 1.0, 0.0])
    g = np.array([0.0, 0.0, 0.0, cfg.slack_weight])
    best, best_f = None, np.inf
    for size in range(0, 5):
        for S in itertools.combinations(range(len(b)), size):
            S = list(S)
            K = np.zeros((4 + size, 4 + size))
            K[:4, :4] = H
            K[:4, 4:] = -A[S].T
            K[4:, :4] = A[S]
            rhs = np.concatenate([-g, b[S]])
            try:
                sol = np.linalg.solve(K, rhs)
            except np.linalg.LinAlgError:
                continue
            if not np.allclose(K @ sol, rhs, atol=1e-9):
                continue
            x, lam = sol[:4], sol[4:]
            if np.all(lam >= -1e-9) and np.all(A @ x >= b - 1e-9):
                f = 0.5 * x @ H @ x + g @ x
                if f < best_f - 1e-12:
                    best, best_f = x, f
    return best


def rows_feasible(grad, rhs, u_blend, box=None):
    """Is there a u with grad_i^T u >= rhs_i for all i (and |u|_inf <= box)? (LP, scipy)."""
    bounds = [(-box, box)] * 3 if box is not None else [(None, None)] * 3
    res = linprog(np.zeros(3), A_ub=-grad, b_ub=-rhs, bounds=bounds, method="highs")
    return res.status == 0


# ---------------------------------------------------------------- barriers
def test_barriers_values_and_gradients():
    cfg = dataclasses.replace(CFG, lateral_walls=True)
    obs = np.array([[[100.0, 50.0, 20.0, 8.0], [0, 0, 0, 0]]])
    r = np.array([[100.0, 62.0, 29.0]])   # offset (0, 12, 9) from the centre: 15 m
    h, grad, valid = barriers(r, obs, np.array([1]), cfg)
    assert h.shape == (1, 8) and grad.shape == (1, 8, 3)
    assert valid[0].tolist() == [True, False] + [True] * 6
    assert h[0, 0] == pytest.approx(15.0 - 8.0)
    np.testing.assert_allclose(grad[0, 0], np.array([0.0, 12.0, 9.0]) / 15.0)
    assert h[0, 1] == np.inf and np.all(grad[0, 1] == 0)
    np.testing.assert_allclose(h[0, 2:], [29.0 - 4.0, 60.0 - 29.0, 100.0, 156.0, 62.0, 66.0])
    # gradient = finite difference of h, for every valid barrier
    eps = 1e-6
    for j in range(3):
        dr = np.zeros(3)
        dr[j] = eps
        hp = barriers(r + dr, obs, np.array([1]), cfg)[0]
        hm = barriers(r - dr, obs, np.array([1]), cfg)[0]
        np.testing.assert_allclose((hp[valid] - hm[valid]) / (2 * eps), grad[..., j][valid], atol=1e-6)
    assert margins(2, cfg).tolist() == [cfg.delta_s] * 2 + [cfg.band_margin] * 6


# ---------------------------------------------------------------- minimality
def test_single_active_constraint_equals_closed_form():
    """One sphere close ahead, free band, commands inside the box: u_S is the projection."""
    rng = np.random.default_rng(1)
    w = 200
    n = rng.normal(size=(w, 3))
    n[:, 2] *= 0.2
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    radius = rng.uniform(5.0, 12.0, w)
    centre = np.array([128.0, 64.0, 30.0])
    r = centre + (radius + rng.uniform(0.0, 5.0, w))[:, None] * n
    u = -rng.uniform(0.0, 1.0, (w, 1)) * CFG.v_max / np.sqrt(3) * np.sign(n)   # towards it, |u|_inf < v_max
    obs = np.concatenate([np.tile(centre, (w, 1)), radius[:, None]], axis=1)[:, None, :]
    counts = np.ones(w, dtype=int)
    u_safe, info = RCBF(CFG, w).filter(u, r, obs, counts)
    h, grad, _ = barriers(r, obs, counts, CFG)
    expect = closed_form_single(u, grad[:, 0], rhs_of(h, grad, 1)[:, 0])
    np.testing.assert_allclose(u_safe - u, expect, atol=1e-7)
    assert info["active"].sum() > w // 4            # the sample exercises the constraint
    assert not info["active"][np.linalg.norm(expect, axis=1) == 0].any()
    np.testing.assert_allclose(info["correction"], np.linalg.norm(expect, axis=1), atol=1e-7)
    np.testing.assert_allclose(info["min_barrier"], h[:, 0])


def test_two_constraints_match_kkt_enumeration():
    """Two spheres within reach (and the speed box): the QP equals an exact active-set enumeration."""
    rng = np.random.default_rng(2)
    w = 60
    r = np.tile([128.0, 64.0, 30.0], (w, 1))
    obs = np.zeros((w, 2, 4))
    for j in range(2):
        n = rng.normal(size=(w, 3))
        n /= np.linalg.norm(n, axis=1, keepdims=True)
        rad = rng.uniform(5.0, 12.0, w)
        obs[:, j, :3] = r + (rad + rng.uniform(0.5, 5.0, w))[:, None] * n
        obs[:, j, 3] = rad
    u = rng.uniform(-CFG.v_max * 1.2, CFG.v_max * 1.2, (w, 3))   # some outside the box
    counts = np.full(w, 2)
    u_safe, info = RCBF(CFG, w).filter(u, r, obs, counts)
    h, grad, valid = barriers(r, obs, counts, CFG)
    C, lo, hi = qp_rows(u, h, grad, valid, 2, CFG)
    n_two = 0
    for i in range(w):
        x = kkt_reference(C[i], lo[i], hi[i])
        np.testing.assert_allclose(u_safe[i] - u[i], x[:3], atol=1e-6)
        assert info["slack"][i] == pytest.approx(x[3], abs=1e-6)
        n_two += np.sum(np.abs(C[i, :2] @ x - lo[i, :2]) < 1e-7) == 2
    assert n_two >= 3                               # some have both spheres active at once


# ---------------------------------------------------------------- feasibility
def add_traps(rng, u, r, obs, counts, n):
    """Worlds 0..n-1: the drone between two spheres on opposite sides, both nearer than delta_s,
    so u^T e >= a_1 and -u^T e >= a_2 with a_1 + a_2 > 0 cannot both hold."""
    e = rng.normal(size=(n, 3))
    e /= np.linalg.norm(e, axis=1, keepdims=True)
    r[:n] = rng.uniform([60, 40, 20], [200, 90, 40], (n, 3))
    for j, sign in enumerate((1.0, -1.0)):
        rad = rng.uniform(5.0, 12.0, n)
        obs[:n, j, :3] = r[:n] + sign * (rad + rng.uniform(0.0, CFG.delta_s - 0.2, n))[:, None] * e
        obs[:n, j, 3] = rad
    counts[:n] = np.maximum(counts[:n], 2)


@pytest.mark.parametrize("backend", ["serial", "parallel"])
def test_random_scenes_satisfy_every_barrier_or_report_infeasible_slack(backend):
    rng = np.random.default_rng(3)
    w, n_trap = 2000, 50
    u, r, obs, counts = random_scene(rng, w)
    add_traps(rng, u, r, obs, counts, n_trap)
    u_safe, info = RCBF(dataclasses.replace(CFG, backend=backend), w).filter(u, r, obs, counts)
    h, grad, valid = barriers(r, obs, counts, CFG)
    rhs = rhs_of(h, grad, obs.shape[1])
    lhs = np.einsum("wmj,wj->wm", grad, u_safe)
    slack = info["slack"]
    assert np.all(np.where(valid, lhs >= rhs - slack[:, None] - TOL, True))
    # slack only where the barriers cannot hold together (LP check), and in every trap
    relaxed = np.flatnonzero(slack > CFG.slack_tol)
    assert set(range(n_trap)) <= set(relaxed.tolist())
    for i in relaxed:
        assert not rows_feasible(grad[i, valid[i]], rhs[i, valid[i]], u[i])
    # the speed bound holds unless it was dropped, and it is dropped only when it had to be
    inside = ~info["box_dropped"]
    assert np.all(np.abs(u_safe[inside]) <= CFG.v_max + TOL)
    dropped = np.flatnonzero(info["box_dropped"])
    assert dropped.size > 20
    for i in dropped:
        assert not rows_feasible(grad[i, valid[i]], rhs[i, valid[i]], u[i], box=CFG.v_max)
    # fast path: u_blend returned unchanged, and it satisfies every row exactly
    fast = info["iterations"] == 0
    assert 0.2 * w < fast.sum() < 0.9 * w
    np.testing.assert_array_equal(u_safe[fast], u[fast])
    assert np.all(np.where(valid[fast], lhs[fast] >= rhs[fast], True))
    assert np.all(np.abs(u[fast]) <= CFG.v_max)
    assert not info["active"][fast].any() and info["active"][~fast].all()


def test_infeasible_pair_gives_the_analytic_slack():
    """Between two spheres 1 m away on either side (inside both margins): u_x >= a and -u_x >= a
    with a = gamma_b (delta_s - 1) + d_max cannot both hold; the QP gives u_S = 0, eps_s = a."""
    r = np.array([[100.0, 60.0, 30.0]])
    obs = np.array([[[100.0 - 9.0, 60.0, 30.0, 8.0], [100.0 + 9.0, 60.0, 30.0, 8.0]]])
    u = np.zeros((1, 3))
    u_safe, info = RCBF(CFG, 1).filter(u, r, obs, np.array([2]))
    a = CFG.gamma_b * (CFG.delta_s - 1.0) + CFG.d_max
    assert info["slack"][0] == pytest.approx(a, abs=1e-7)
    np.testing.assert_allclose(u_safe, 0.0, atol=1e-7)
    assert info["min_barrier"][0] == pytest.approx(1.0)


def test_safety_has_priority_over_the_speed_box():
    cfg = CFG
    # inside the margin of a sphere to the -x: needs u_x >= gamma (delta_s - h) + d_max > v_max
    h0 = -2.5
    r = np.array([[100.0, 60.0, 30.0], [100.0, 60.0, 30.0]])
    obs = np.array([[[100.0 - 8.0 - h0, 60.0, 30.0, 8.0]], [[10.0, 10.0, 30.0, 5.0]]])
    u = np.array([[0.0, 0.0, 0.0], [9.0, -10.0, 1.0]])
    u_safe, info = RCBF(cfg, 2).filter(u, r, obs, np.array([1, 1]))
    need = cfg.gamma_b * (cfg.delta_s - h0) + cfg.d_max
    assert need > cfg.v_max
    np.testing.assert_allclose(u_safe[0], [need, 0.0, 0.0], atol=1e-7)
    assert info["box_dropped"][0] and info["slack"][0] < 1e-7
    # free space: the box only clips, a QP correction
    np.testing.assert_allclose(u_safe[1], [8.0, -8.0, 1.0], atol=1e-7)
    assert info["active"][1] and not info["box_dropped"][1]
    # without the box the same command passes unchanged
    u_free, info_free = RCBF(dataclasses.replace(cfg, speed_box=False), 2).filter(u, r, obs, [1, 1])
    np.testing.assert_array_equal(u_free[1], u[1])
    assert info_free["iterations"][1] == 0


# ---------------------------------------------------------------- closed loop
def _nearest_obstacle_grad(r, obs, counts, cfg):
    h, grad, valid = barriers(r, obs, counts, cfg)
    k = obs.shape[1]
    j = np.argmin(np.where(valid[:, :k], h[:, :k], np.inf), axis=1)
    return grad[np.arange(len(r)), j]


def _run_episodes(u_of, r, obs, counts, steps, disturbance, cfg=CFG):
    """Kinematic Eq. (dynamics) r+ = r + dt (u_safe + d), d worst case; returns min h per world and
    the checks of the discrete-time decay h_eff+ >= (1 - gamma_b dt) h_eff."""
    w, k = obs.shape[:2]
    f = RCBF(cfg, w)
    m = margins(k, cfg)
    h, _, valid = barriers(r, obs, counts, cfg)
    h_min = h.copy()
    decay_ok = True
    for _ in range(steps):
        u_safe, info = f.filter(u_of(r), r, obs, counts)
        assert np.all(info["slack"] <= cfg.slack_tol)
        d = cfg.d_max * disturbance(r)
        r = r + cfg.dt * (u_safe + d)
        h_new = barriers(r, obs, counts, cfg)[0]
        decay_ok &= bool(np.all(np.where(valid, (h_new - m) >= (1 - cfg.gamma_b * cfg.dt) * (h - m) - 1e-7,
                                         True)))
        h = h_new
        h_min = np.minimum(h_min, h)
    return h_min, decay_ok, r


def test_straight_at_an_obstacle_at_vmax_never_enters_the_margin():
    rng = np.random.default_rng(4)
    w = 48
    obs = np.full((w, 3, 4), np.nan)
    centre = np.column_stack([rng.uniform(60, 200, w), rng.uniform(40, 90, w), rng.uniform(20, 40, w)])
    rad = rng.uniform(5.0, 12.0, w)
    obs[:, 0, :3], obs[:, 0, 3] = centre, rad
    # in half of the worlds a second sphere, far off near one end of the domain
    obs[:, 1] = np.column_stack([centre + [0.0, 0.0, 0.0], rad])
    obs[:, 1, 0] = np.where(centre[:, 0] > 128, 12.0, 244.0)
    obs[:, 1, 3] = 5.0
    counts = rng.integers(1, 3, size=w)
    az = rng.uniform(0, 2 * np.pi, w)
    el = rng.uniform(-0.3, 0.3, w)
    n = np.column_stack([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)])
    r0 = centre + (rad + 25.0)[:, None] * n
    # aim at the centre plus an offset (glancing to head-on approaches)
    offset = rng.uniform(-1.0, 1.0, (w, 3)) * rad[:, None] * rng.uniform(0, 1, (w, 1))
    target = centre + offset

    def policy(r):
        d = target - r
        return CFG.v_max * d / np.maximum(np.linalg.norm(d, axis=1, keepdims=True), 1e-9)

    def into_obstacle(r):
        return -_nearest_obstacle_grad(r, obs, counts, CFG)

    h_min, decay_ok, r_end = _run_episodes(policy, r0, obs, counts, 120, into_obstacle)
    k = obs.shape[1]
    used = np.arange(k)[None, :] < counts[:, None]
    assert np.all(h_min[:, :k][used] >= CFG.delta_s - 1e-6)
    assert np.all(h_min[:, :k][used] >= 0.0)
    assert np.all(h_min[:, k:] >= CFG.band_margin - 1e-6)       # z stayed in [4.5, 59.5]
    assert decay_ok
    # the filter really worked: every episode reached the margin of the sphere it flew at
    assert np.all(h_min[:, 0] < CFG.delta_s + 0.05)


def test_band_barriers_keep_z_inside_the_flight_band():
    """Full speed down (worlds 0, 2) or up (1, 3), the disturbance pushing the same way."""
    r0 = np.array([[50.0, 50.0, 10.0], [80.0, 50.0, 50.0], [50.0, 90.0, 4.6], [90.0, 90.0, 59.4]])
    w = len(r0)
    vertical = np.array([-1.0, 1.0, -1.0, 1.0])
    push = np.column_stack([np.zeros(w), np.zeros(w), vertical])

    def policy(r):
        return CFG.v_max * np.column_stack([np.full(w, 0.6), np.zeros(w), vertical])

    h_min, decay_ok, r_end = _run_episodes(policy, r0, np.zeros((w, 0, 4)), np.zeros(w, int), 100,
                                           lambda r: push)
    z_lo, z_hi = CFG.z_min + CFG.band_margin, CFG.z_max - CFG.band_margin
    assert np.all(h_min >= CFG.band_margin - 1e-6) and decay_ok
    assert np.all((r_end[:, 2] >= z_lo - 1e-6) & (r_end[:, 2] <= z_hi + 1e-6))
    np.testing.assert_allclose(r_end[:, 2], [z_lo, z_hi, z_lo, z_hi], atol=1e-2)   # settled at the edge


# ---------------------------------------------------------------- warm start, batching, API
def _approach_sequence(steps=60, w=12, seed=5):
    """Inputs of a closed loop that flies at v_max into 3-5 spheres (the filter's hard case)."""
    rng = np.random.default_rng(seed)
    u, r, obs, counts = random_scene(rng, w)
    target = np.where(np.arange(obs.shape[1])[None, :, None] < 1, obs[..., :3], 0.0).sum(axis=1)
    f = RCBF(CFG, w)
    seq = []
    for _ in range(steps):
        d = target - r
        u = CFG.v_max * d / np.maximum(np.linalg.norm(d, axis=1, keepdims=True), 1e-9)
        seq.append((u, r.copy()))
        u_safe, _ = f.filter(u, r, obs, counts)
        r = r + CFG.dt * u_safe
    return seq, obs, counts


@pytest.mark.parametrize("backend", ["serial", "parallel"])
def test_warm_start_equals_cold_start(backend):
    seq, obs, counts = _approach_sequence()
    w = len(counts)
    warm = RCBF(dataclasses.replace(CFG, backend=backend), w)
    cold = RCBF(dataclasses.replace(CFG, backend=backend, warm_start=False), w)
    n_solved = 0
    for u, r in seq:
        a, ia = warm.filter(u, r, obs, counts)
        b, ib = cold.filter(u, r, obs, counts)
        np.testing.assert_allclose(a, b, atol=1e-7)
        np.testing.assert_allclose(ia["slack"], ib["slack"], atol=1e-7)
        n_solved += int((ia["iterations"] > 0).sum())
    assert n_solved > 50


def test_batched_equals_per_world_loop_and_backends_agree():
    seq, obs, counts = _approach_sequence(steps=30)
    w = len(counts)
    batched = {be: RCBF(dataclasses.replace(CFG, backend=be), w) for be in ("serial", "parallel")}
    single = [RCBF(CFG, 1) for _ in range(w)]
    for u, r in seq:
        outs = {be: f.filter(u, r, obs, counts) for be, f in batched.items()}
        loop = [single[i].filter(u[i:i + 1], r[i:i + 1], obs[i:i + 1], counts[i:i + 1]) for i in range(w)]
        u_loop = np.concatenate([o[0] for o in loop])
        np.testing.assert_allclose(outs["serial"][0], u_loop, atol=1e-7)
        np.testing.assert_allclose(outs["parallel"][0], u_loop, atol=1e-7)
        for key in ("active", "box_dropped"):
            np.testing.assert_array_equal(outs["serial"][1][key], np.concatenate([o[1][key] for o in loop]))
        np.testing.assert_array_equal(outs["serial"][1]["min_barrier"],
                                      np.concatenate([o[1]["min_barrier"] for o in loop]))


def test_info_fields_shapes_and_types():
    seq, obs, counts = _approach_sequence(steps=1, w=5)
    u, r = seq[0]
    u_safe, info = RCBF(CFG, 5).filter(u, r, obs, counts)
    assert u_safe.shape == (5, 3) and u_safe.dtype == np.float64
    assert set(info) == {"active", "correction", "min_barrier", "min_band", "slack", "box_dropped", "iterations"}
    for v in info.values():
        assert isinstance(v, np.ndarray) and v.shape == (5,)
    np.testing.assert_allclose(info["correction"], np.linalg.norm(u_safe - u, axis=1))


def test_lateral_walls_keep_the_drone_inside_the_domain():
    cfg = dataclasses.replace(CFG, lateral_walls=True)
    r = np.array([[1.0, 64.0, 30.0], [255.0, 127.2, 30.0]])
    u = np.array([[-8.0, 0.0, 0.0], [8.0, 8.0, 0.0]])
    u_safe, info = RCBF(cfg, 2).filter(u, r, np.zeros((2, 0, 4)), [0, 0])
    # h = 1 m (0.5 m beyond the margin): u_x >= -gamma_b (1 - 0.5) + d_max
    assert u_safe[0, 0] == pytest.approx(-cfg.gamma_b * 0.5 + cfg.d_max, abs=1e-7)
    assert u_safe[1, 1] == pytest.approx(cfg.gamma_b * (0.8 - 0.5) - cfg.d_max, abs=1e-7)
    assert info["min_band"][1] == pytest.approx(0.8)
    u_open, _ = RCBF(CFG, 2).filter(u, r, np.zeros((2, 0, 4)), [0, 0])
    np.testing.assert_array_equal(u_open, u)          # walls off by default: no lateral barrier


@pytest.mark.parametrize("field, change, match", [
    ("u_blend", lambda a: a.update(u=np.zeros((2, 2))), "u_blend has shape"),
    ("u_blend", lambda a: a.update(u=np.full((2, 3), np.nan)), "u_blend holds non-finite"),
    ("r", lambda a: a.update(r=np.zeros((3, 3))), "r has shape"),
    ("r", lambda a: a.update(r=np.zeros(3)), "r has shape"),
    ("obstacles", lambda a: a.update(obs=np.zeros((2, 2, 3))), "obstacles has shape"),
    ("obstacles", lambda a: a.update(obs=np.zeros((2, 9, 4))), "obstacles has 9 slots"),
    ("obstacles", lambda a: a["obs"].__setitem__((0, 0, 3), -1.0), "obstacles radius"),
    ("obstacles", lambda a: a["obs"].__setitem__((0, 0, 0), np.nan), "obstacles holds non-finite"),
    ("counts", lambda a: a.update(counts=np.array([1, 3])), "counts = .* must lie in"),
    ("counts", lambda a: a.update(counts=np.array([1.5, 1.0])), "counts = .* must hold integers"),
    ("counts", lambda a: a.update(counts=np.array([1])), "counts has shape"),
])
def test_bad_inputs_raise_naming_the_field(field, change, match):
    args = {"u": np.zeros((2, 3)), "r": np.array([[10.0, 10.0, 10.0], [20.0, 20.0, 20.0]]),
            "obs": np.array([[[50.0, 50.0, 20.0, 5.0], [0, 0, 0, 0]]] * 2), "counts": np.array([1, 1])}
    change(args)
    with pytest.raises(ConfigError, match=match):
        RCBF(CFG, 2).filter(args["u"], args["r"], args["obs"], args["counts"])


def test_bad_config_and_nworld_raise():
    with pytest.raises(ConfigError, match="gamma_b"):
        RCBFConfig(gamma_b=11.0)                      # gamma_b * dt = 1.1 > 1
    with pytest.raises(ConfigError, match="backend"):
        RCBFConfig(backend="gpu")
    with pytest.raises(ConfigError, match="z_max"):
        RCBFConfig(z_min=10.0, z_max=10.5)
    with pytest.raises(ConfigError, match="slack_weight"):
        RCBFConfig(slack_weight=0.5)
    with pytest.raises(ValueError, match="nworld"):
        RCBF(CFG, 0)
    RCBFConfig(gamma_b=10.0)                          # gamma_b * dt = 1 is allowed


@pytest.mark.parametrize("walls", [False, True], ids=["band", "walls"])
def test_native_pass_equals_the_numpy_formulas_bit_for_bit(walls):
    """barriers_native.filter_pass (the filter's per-step pass in C++) gives barriers.barrier_values,
    barrier_lower_bounds, the fast-path test and the smallest barriers bit for bit, on random scenes
    with unused slots holding nan, a drone at a sphere's centre (no direction) and one with no
    obstacle; its flags name the worlds whose used slots fail check_obstacle_values."""
    from gsl_mujoco.safety.barriers import barrier_values
    from gsl_mujoco.safety.barriers_native import filter_pass
    from gsl_mujoco.safety.rcbf import barrier_lower_bounds

    cfg = dataclasses.replace(CFG, lateral_walls=walls)
    rng = np.random.default_rng(7)
    u, r, obs, counts = random_scene(rng, 400, k_max=cfg.max_obstacles, cfg=cfg)
    u *= 1.5                                                          # some beyond v_max
    r[0] = obs[0, 0, :3]
    counts[1] = 0
    m = cfg.max_obstacles + (6 if walls else 2)
    got = filter_pass(r, u, obs, counts.astype(np.int64), m, cfg)
    h, grad, valid = barrier_values(r, obs, counts, cfg)
    lower = barrier_lower_bounds(u, h, grad, valid, cfg.max_obstacles, cfg)
    outside = np.any(lower > 0.0, axis=1) | np.any(np.abs(u) > cfg.v_max, axis=1)
    k = cfg.max_obstacles
    for name, want in (("h", h), ("grad", grad), ("valid", valid), ("lower", lower), ("outside", outside),
                       ("min_barrier", h[:, :k].min(axis=1)), ("min_band", h[:, k:].min(axis=1))):
        assert got[name].dtype == want.dtype and np.array_equal(got[name], want), name
    assert 0 < outside.sum() < len(outside) and np.all(got["flags"] == 0)
    bad = obs.copy()
    bad[3, 0, 3] = 0.0
    bad[5, 1, 2] = np.inf
    assert np.flatnonzero(filter_pass(r, u, bad, counts.astype(np.int64), m, cfg)["flags"]).tolist() == [3, 5]
