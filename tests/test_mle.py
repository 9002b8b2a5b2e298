"""MLE by projected correlation, Eq. (proj_mle): hand-checked score, invariances, recovery of a
known source from forward-model data along a survey, window bookkeeping."""
import numpy as np
import pytest
import warp as wp

from gsl_mujoco.config import ConfigError, ForwardConfig, MLEConfig, PlumeConfig, SensorConfig
from gsl_mujoco.estimation import forward
from gsl_mujoco.estimation import mle as mle_module
from gsl_mujoco.estimation.forward import ForwardModel
from gsl_mujoco.estimation.mle import MLE, ScoreMemo, centred, projected_correlation
from gsl_mujoco.estimation.window_device import DeviceWindow

PLUME = PlumeConfig()


def test_projected_correlation_hand_checked():
    # Y = (1, 2, 4), a = (0, 1, 3): Y.a = 14, 1.Y = 7, 1.a = 4, a.a = 10, N = 3:
    # num = (14 - 28/3)^2 = (14/3)^2, den = 10 - 16/3 = 14/3 -> score = 14/3.
    Y = np.array([[1.0, 2.0, 4.0]])
    A = np.array([[[0.0, 1.0, 3.0]]])
    assert projected_correlation(Y, A, 0.0)[0, 0] == pytest.approx(14 / 3, rel=1e-12)
    # eps_mle enters the denominator: 14/3 -> (196/9) / (14/3 + 1)
    assert projected_correlation(Y, A, 1.0)[0, 0] == pytest.approx((196 / 9) / (14 / 3 + 1), rel=1e-12)


def test_projected_correlation_invariances():
    rng = np.random.default_rng(0)
    Y = rng.normal(size=(3, 20))
    A = rng.normal(size=(3, 6, 20))
    s = projected_correlation(Y, A, 0.0)
    np.testing.assert_allclose(projected_correlation(Y + 7.5, A, 0.0), s, rtol=1e-10)    # offset of Y
    np.testing.assert_allclose(projected_correlation(2.5 * Y, A, 0.0), 6.25 * s, rtol=1e-10)  # scale^2
    np.testing.assert_array_equal(np.argmax(projected_correlation(-3 * Y + 1, A, 0.0), 1), np.argmax(s, 1))
    np.testing.assert_allclose(projected_correlation(Y, 4.0 * A - 2.0, 0.0), s, rtol=1e-10)  # scale of a
    # a perfect prediction scores the full centred energy of Y, and beats every other hypothesis
    A[:, 2] = 3.0 * Y + 1.0
    best = projected_correlation(Y, A, 0.0)
    np.testing.assert_allclose(best[:, 2], ((Y - Y.mean(1, keepdims=True)) ** 2).sum(1), rtol=1e-10)
    assert np.all(np.argmax(best, 1) == 2)
    # non-negative scale: an anti-correlated prediction scores 0
    A[:, 3] = -Y
    assert np.all(projected_correlation(Y, A, 0.0, nonnegative=True)[:, 3] == 0)


def test_projected_correlation_mask_equals_dropping_samples():
    rng = np.random.default_rng(1)
    Y, A = rng.normal(size=(2, 12)), rng.normal(size=(2, 4, 12))
    mask = np.zeros((2, 12), bool)
    mask[:, :7] = True
    np.testing.assert_allclose(projected_correlation(Y, A, 1e-3, mask),
                               projected_correlation(Y[:, :7], A[:, :, :7], 1e-3), rtol=1e-12)


@pytest.mark.parametrize("nonnegative", [False, True])
def test_fused_correlation_kernel_equals_the_score_of_the_predictions(nonnegative):
    """ForwardModel.correlation (one thread sums a hypothesis over the window) = Eq. (proj_mle) of
    ForwardModel.predict, with a mask and per-sample winds; float32 model, float64 sums."""
    model = ForwardModel(PLUME, ForwardConfig(backend="warp"))
    rng = np.random.default_rng(2)
    pts = rng.uniform([40, 30, 2], [200, 100, 20], (3, 50, 3))
    wind = rng.normal([1.5, 0.2, 0.0], 0.3, (3, 50, 3))
    hyp = rng.uniform([0, 0, 0], [256, 128, 12], (3, 30, 3))
    hyp[:, 0] = [50, 50, 5]                      # a hypothesis the samples come from: a large score
    Y = model.predict(pts, wind, hyp[:, :1])[:, 0] + 1e-4 * rng.normal(size=(3, 50))
    mask = rng.uniform(size=(3, 50)) < 0.7
    mask[2] = False                              # an empty window scores 0
    want = projected_correlation(Y, model.predict(pts, wind, hyp), 1e-9, mask, nonnegative)
    window = model.upload_window(centred(Y, mask.astype(float)), mask, pts, wind)
    got = model.correlation(window, hyp, 1e-9, nonnegative)
    assert got.shape == (3, 30) and got.dtype == np.float64
    np.testing.assert_allclose(got, want, rtol=2e-4, atol=1e-6 * want.max())
    assert np.all(got[2] == 0) and np.all(np.argmax(got[:2], 1) == 0)
    todo = rng.uniform(size=(3, 30)) < 0.5           # skipped hypotheses score 0, the others the same
    part = model.correlation(window, hyp, 1e-9, nonnegative, todo)
    np.testing.assert_array_equal(part, np.where(todo, got, 0.0))
    with pytest.raises(ConfigError, match="backend"):
        ForwardModel(PLUME).upload_window(centred(Y, mask.astype(float)), mask, pts, wind)


def test_device_cache_of_predictions_scores_like_the_host_cache():
    """The warp backend's coarse pass: columns written into a device cache one sample at a time
    (ring slots, rows of some worlds only), then Eq. (proj_mle) from the cache = the numpy score of
    the same predictions."""
    model = ForwardModel(PLUME, ForwardConfig(backend="warp"))
    rng = np.random.default_rng(6)
    W, N = 3, 40
    grid = rng.uniform([0, 0, 0], [256, 128, 12], (64, 3))
    pts = rng.uniform([40, 30, 2], [200, 100, 20], (W, N, 3))
    wind = rng.normal([1.5, 0.2, 0.0], 0.3, (W, N, 3))
    cache = model.cache((W, len(grid), N))
    ring = DeviceWindow(W, N, "cpu")
    for j in range(N):                               # one new sample per step, as MLE.add
        rows = np.array([0, 2]) if j % 2 else np.arange(W)
        samples = ring.write(rows, np.full(rows.size, j), np.zeros(rows.size), pts[rows, j], wind[rows, j])
        model.predict_into(cache, samples, model.vectors(grid))
    Y = rng.uniform(0, 1e-3, (W, N))
    mask = np.arange(N)[None, :] < np.array([[N], [N - 5], [N]])
    rows = np.array([0, 2])
    window = model.upload_window(centred(Y[rows], mask[rows].astype(float)), mask[rows], pts[rows], wind[rows])
    got = model.cached_correlation(cache, rows, window, 1e-9, True).numpy()
    want = projected_correlation(Y[rows], ForwardModel(PLUME).predict(pts[rows], wind[rows],
                                                                      np.broadcast_to(grid, (2,) + grid.shape)),
                                 1e-9, mask[rows], True)
    assert got.shape == (2, len(grid)) and want.max() > 0
    np.testing.assert_allclose(got, want, rtol=2e-4, atol=1e-6 * want.max())


@pytest.mark.parametrize("tail", [(), (4,)], ids=["scores", "predictions"])
def test_score_memo_evaluates_each_distinct_position_once_and_returns_full_values(tail):
    """Repeated positions (within a call, or from the previous call) are not evaluated again, and
    every returned value equals a full evaluation: scores (n,H) or predictions (n,H,N)."""
    rng = np.random.default_rng(3)
    weights = np.arange(1.0, 1.0 + 3 * int(np.prod(tail))).reshape((3,) + tail)
    value_of = lambda cand: np.sin(np.tensordot(cand, weights, axes=1))   # any deterministic value
    calls = []

    def evaluate(cand, todo):
        calls.append(int(todo.sum()))
        return np.where(todo.reshape(todo.shape + (1,) * len(tail)), value_of(cand), np.nan)

    memo = ScoreMemo(evaluate)
    a = rng.integers(0, 5, (2, 27, 3)).astype(float)       # many repeats inside the set
    np.testing.assert_array_equal(memo(a), value_of(a))
    assert calls[0] == sum(len(np.unique(a[w], axis=0)) for w in range(2)) < a.shape[0] * a.shape[1]
    b = a + np.array([1.0, 0.0, 0.0])                      # a shifted stencil: overlaps the last one
    np.testing.assert_array_equal(memo(b), value_of(b))
    new = sum(len({tuple(p) for p in b[w]} - {tuple(p) for p in a[w]}) for w in range(2))
    assert calls[1] == new < sum(len(np.unique(b[w], axis=0)) for w in range(2))
    np.testing.assert_array_equal(memo(b), value_of(b))    # all repeats: nothing evaluated
    assert len(calls) == 2


def test_predictions_of_the_todo_hypotheses_are_those_of_the_full_prediction(monkeypatch):
    """The numpy search predicts only its new positions, in blocks of worlds ordered by their
    count, and gets the very numbers of one full predict() there."""
    monkeypatch.setattr(forward, "PAIR_BLOCK", 3000)               # several blocks of worlds
    rng = np.random.default_rng(5)
    mle = MLE(MLEConfig(), PLUME, nworld=5)
    R = rng.uniform((20, 10, 1), (200, 110, 11), (5, 40, 3))
    U = np.tile(rng.normal(size=(5, 1, 3)), (1, 40, 1))
    cand = rng.uniform((0, 0, 0), (256, 128, 12), (5, 27, 3))
    todo = rng.random((5, 27)) < np.array([0.9, 0.1, 0.5, 0.0, 0.3])[:, None]
    got = mle._predict_where(R, U, cand, todo)
    want = ForwardModel(PLUME).predict(R, U, cand)
    assert todo.sum() > 0 and (want[todo] > 0).any()
    np.testing.assert_array_equal(got[todo], want[todo])


def test_search_with_memo_gives_the_estimates_of_full_evaluations(monkeypatch):
    """Skipping repeated positions changes no estimate: the same bits as scoring every candidate."""
    src, wind, path = survey(6, seed=3)
    estimates = []
    for memo in (ScoreMemo, lambda evaluate: lambda cand: evaluate(cand, np.ones(cand.shape[:2], bool))):
        monkeypatch.setattr(mle_module, "ScoreMemo", memo)
        mle = MLE(MLEConfig(alpha=0.0, window=len(path)), PLUME, nworld=6)
        estimates.append(run_survey(mle, src, wind, path, 3e-4, np.random.default_rng(4))[0])
    np.testing.assert_array_equal(estimates[0], estimates[1])


def survey(nworld, seed):
    """Sources, winds and a lawnmower of crosswind legs from 5 m upwind to 45 m downwind."""
    rng = np.random.default_rng(seed)
    src = np.stack([rng.uniform(60, 190, nworld), rng.uniform(40, 90, nworld), rng.uniform(0, 12, nworld)], 1)
    ang = rng.uniform(-np.pi, np.pi, nworld)
    wind = np.stack([1.5 * np.cos(ang), 1.5 * np.sin(ang), np.zeros(nworld)], 1)
    ex = wind / 1.5
    ey = np.stack([-ex[:, 1], ex[:, 0], np.zeros(nworld)], 1)
    path = []
    for leg, s in enumerate(np.linspace(-5, 45, 6)):
        for c in np.linspace(-30, 30, 60) * (1 if leg % 2 == 0 else -1):
            r = src + s * ex + c * ey
            r[:, 2] = 3 + 2 * leg
            path.append(r)
    return src, wind, path


def run_survey(mle, src, wind, path, noise, rng):
    model = ForwardModel(PLUME)
    for r in path:
        y = model.at(r[:, None], wind, src)[:, 0] + SensorConfig().bias + noise * rng.normal(size=len(src))
        mle.add(y, r, wind)
    return mle.estimate()


@pytest.mark.parametrize("backend", ["numpy", "warp"])
def test_recovers_source_noise_free_within_one_fine_cell(backend):
    src, wind, path = survey(6, seed=3)
    # eps_mle ~ 0: with exact data the regulariser's pull toward the path is the only bias left
    mle = MLE(MLEConfig(alpha=0.0, window=len(path), eps_mle=1e-12), PLUME, nworld=6,
              forward_cfg=ForwardConfig(backend=backend))
    theta, valid = run_survey(mle, src, wind, path, 0.0, np.random.default_rng(0))
    assert valid.all()
    err = np.abs(theta - src)
    print("noise-free |error| per axis [m]:", np.round(err, 2).tolist(), "fine cell:", mle.fine_spacing)
    assert np.all(err <= mle.fine_spacing + 1e-9)


def fused_host_search(mle, idx):
    """MLE._search as a host loop over ForwardModel.correlation's scores, equal scores ranked by index:
    the reference for the device search (mle_device.py)."""
    cfg, model = mle.cfg, mle.forward
    mask = np.arange(cfg.window)[None, :] < np.minimum(mle._count[idx], cfg.window)[:, None]
    window = model.upload_window(centred(mle._y[idx], mask.astype(float)), mask, mle._r[idx], mle._u[idx])
    score = lambda cand: model.correlation(window, cand, cfg.eps_mle, cfg.nonnegative)
    top = lambda cand: np.take_along_axis(cand, np.argsort(-score(cand), axis=1, kind="stable")[:, :cfg.refine_top, None], 1)
    lo, hi = mle.bounds[:, 0], mle.bounds[:, 1]
    centres, spacing = top(np.broadcast_to(mle.coarse_grid, (len(idx),) + mle.coarse_grid.shape)), mle.coarse_spacing
    for _ in range(cfg.refine_levels):
        spacing = spacing / 2.0
        centres = top(np.clip(centres[:, :, None, :] + mle_module._STENCIL * spacing, lo, hi).reshape(len(idx), -1, 3))
    best = centres[:, 0]
    for _ in range(cfg.polish_steps):
        cand = np.clip(best[:, None, :] + mle_module._STENCIL * spacing, lo, hi)
        step = np.argmax(score(cand), axis=1)
        if np.all(step == mle_module._CENTRE):
            break
        best = cand[np.arange(len(idx)), step]
    return best


@pytest.mark.parametrize("device", ["cpu", pytest.param("cuda", marks=pytest.mark.skipif(
    not wp.is_cuda_available(), reason="no CUDA device"))])
@pytest.mark.parametrize("queue_above", [0, 6 * 27, 10**9])
def test_device_search_gives_the_estimates_of_the_host_loop(queue_above, device):
    """The warp backend's search as kernels (masked hill-climb rounds) gives the very estimates of the
    host loop over the same fused scores, along a survey and for any subset of searching worlds (a
    world's estimate does not depend on which others search with it): with every scoring through the
    queue of distinct positions (the CPU's default), with the refinement's only, and with none (every
    candidate scored, as on a card that runs them all at once); on a card with its lanes a candidate
    (forward_kernels.SCORE_LANES), in both the search and the host loop's scores."""
    src, wind, path = survey(6, seed=3)
    mle = MLE(MLEConfig(alpha=0.0, window=len(path), polish_steps=12), PLUME, nworld=6,
              forward_cfg=ForwardConfig(backend="warp"), device=device)
    mle._device_search.queue_above = queue_above
    model, rng, checked = ForwardModel(PLUME), np.random.default_rng(4), 0
    for step, r in enumerate(path):
        y = model.at(r[:, None], wind, src)[:, 0] + SensorConfig().bias + 3e-4 * rng.normal(size=len(src))
        mle.add(y, r, wind)
        if step % 40 == 39:
            idx = np.arange(6)
            got = mle._search(idx)
            np.testing.assert_array_equal(got, fused_host_search(mle, idx))
            np.testing.assert_array_equal(mle._search(np.array([4, 1])), got[[4, 1]])
            checked += 1
    assert checked == len(path) // 40
    assert np.median(np.linalg.norm(got - src, axis=1)) < 5.0


def test_search_by_blocks_of_worlds_gives_the_same_estimates(monkeypatch):
    """The numpy search scores blocks of whole worlds (cache-sized); the estimates are the very same
    as with all worlds in one block."""
    src, wind, path = survey(6, seed=3)
    estimates = []
    for block in (10 ** 9, 2048):                                    # one world a block, runs of hypotheses
        monkeypatch.setattr(forward, "PAIR_BLOCK", block)
        mle = MLE(MLEConfig(alpha=0.0, window=len(path)), PLUME, nworld=6)
        estimates.append(run_survey(mle, src, wind, path, 3e-4, np.random.default_rng(4))[0])
    np.testing.assert_array_equal(estimates[0], estimates[1])
    assert np.median(np.linalg.norm(estimates[0] - src, axis=1)) < 5.0


def test_recovers_source_with_sensor_noise(capsys):
    src, wind, path = survey(6, seed=3)
    medians = {}
    for noise in (1e-4, 3e-4, 1e-3):
        mle = MLE(MLEConfig(alpha=0.0, window=len(path)), PLUME, nworld=6)   # default eps_mle
        theta, valid = run_survey(mle, src, wind, path, noise, np.random.default_rng(1))
        err = np.linalg.norm(theta - src, axis=1)
        medians[noise] = float(np.median(err))
        with capsys.disabled():
            print(f"\nsigma_e = {noise:g} kg/m^3: localisation error [m] = {np.round(err, 2).tolist()}, "
                  f"median {medians[noise]:.2f}")
    assert medians[1e-4] < 3.0 and medians[3e-4] < 3.0 and medians[1e-3] < 20.0


def test_validity_waits_for_detections_and_window_is_time_ordered():
    cfg = MLEConfig(alpha=0.0, window=4, min_detections=2)
    mle = MLE(cfg, PLUME, nworld=2)
    b = SensorConfig().bias
    wind = np.array([[1.5, 0, 0], [1.5, 0, 0]])
    for k in range(6):
        y = np.array([b + (1e-2 if k in (1, 4) else 0.0), b + 1e-2])
        mle.add(y, np.full((2, 3), float(k)), wind, mask=np.array([True, k < 2]))
        theta, valid = mle.estimate()
        assert valid[0] == (k == 4)            # detections at k = 1 and 4 share the window only at k = 4
        assert valid[1] == (k >= 1)
    win = mle.window()
    np.testing.assert_array_equal(win["count"], [4, 2])
    np.testing.assert_array_equal(win["r"][0, :, 0], [2, 3, 4, 5])            # oldest first
    np.testing.assert_array_equal(win["mask"][1], [True, True, False, False])
    assert np.all(np.isfinite(theta)) and np.all(theta[:, 2] <= 12.0)
    newest = mle.newest([1, 0], 3)                                            # the window's newest three
    np.testing.assert_array_equal(newest["r"][1, :, 0], [3, 4, 5])
    np.testing.assert_array_equal(newest["r"][0, :2, 0], [0, 1])                # then a masked entry
    np.testing.assert_array_equal(newest["mask"], [[True, True, False], [True, True, True]])
    for key in ("y", "r", "wind"):
        np.testing.assert_array_equal(newest[key][1], win[key][0, 1:])
    mle.reset([1])
    assert mle.window()["count"][1] == 0 and not mle.estimate()[1][1]


@pytest.mark.parametrize("device", ["cpu", pytest.param("cuda", marks=pytest.mark.skipif(
    not wp.is_cuda_available(), reason="no CUDA device"))])
def test_device_mirror_of_the_window_holds_the_host_samples(device):
    """With the warp backend the window's mirror on the device (window_device.py) gives the host's
    samples through masked steps, ring wrap-arounds and resets: newest_on_device is newest() bit for
    bit, and the search's window is upload_window() of the host's samples (the centred y to float32
    rounding of the mean, the rest exactly)."""
    cfg, sensor = MLEConfig(alpha=-0.3, window=7), SensorConfig()
    mle = MLE(cfg, PLUME, nworld=4, forward_cfg=ForwardConfig(backend="warp"), device=device)
    rng = np.random.default_rng(2)
    seen = set()
    for k in range(40):
        if k in (12, 25):
            mle.reset([k % 4, 3])
        y = sensor.bias + np.where(rng.random(4) < 0.5, rng.uniform(1e-3, 1e-2, 4), 0.0)
        mle.add(y, rng.uniform(0, 100, (4, 3)), rng.normal(1.5, 0.3, (4, 3)), mask=rng.random(4) < 0.8)
        rows = np.array([3, 0, 2]) if k % 2 else np.array([1])
        for n in (3, 7, 9):
            host, device = mle.newest(rows, n), mle.newest_on_device(rows, n)
            for key in ("y", "r", "wind", "mask"):
                np.testing.assert_array_equal(device[key].cpu().numpy(), host[key])
        filled = np.minimum(mle._count[rows], cfg.window)
        seen |= {"filling" if c < cfg.window else "wrapped" for c in mle._count[rows]}
        mask = np.arange(cfg.window)[None, :] < filled[:, None]
        want = mle.forward.upload_window(centred(mle._y[rows], mask.astype(float)), mask, mle._r[rows],
                                         mle._u[rows]).numpy()
        got = mle._device_window.search_window(rows, filled).cpu().numpy()
        np.testing.assert_array_equal(got[..., 1:], want[..., 1:])
        np.testing.assert_allclose(got[..., 0], want[..., 0], rtol=1e-6, atol=1e-12)
    assert seen == {"filling", "wrapped"}


def test_detections_are_counted_as_samples_enter_and_leave_the_window():
    """The running count equals a recount of the window's detections through masked steps, ring
    wrap-arounds and a reset."""
    cfg, sensor = MLEConfig(alpha=0.0, window=7), SensorConfig()
    mle, rng = MLE(cfg, PLUME, nworld=3), np.random.default_rng(8)
    for k in range(60):
        if k == 30:
            mle.reset([2])
        y = sensor.bias + np.where(rng.random(3) < 0.4, 1e-2, 0.0)
        mle.add(y, rng.uniform(10, 50, (3, 3)), np.array([[1.5, 0, 0]] * 3), mask=rng.random(3) < 0.7)
        win = mle.window()
        recount = ((win["y"] - sensor.bias > sensor.detection_threshold) & win["mask"]).sum(axis=1)
        np.testing.assert_array_equal(mle.detections(), recount)
    assert mle.detections().max() > 0


def test_bad_config_and_inputs():
    with pytest.raises(ConfigError, match="alpha"):
        MLEConfig(alpha=0.5)
    with pytest.raises(ConfigError, match="window"):
        MLEConfig(window=1)
    with pytest.raises(ConfigError, match="bounds"):
        MLE(MLEConfig(), PLUME, 1, bounds=((0, 10), (5, 5), (0, 1)))
    with pytest.raises(ConfigError):
        MLE(MLEConfig(), PLUME, 2).add(np.zeros(3), np.zeros((3, 3)), np.zeros((3, 3)))
