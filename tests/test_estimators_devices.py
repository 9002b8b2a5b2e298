"""CPU and CUDA give the same onboard estimators (forward.backend 'warp'): the MLE's search as
kernels and the particle filter on the device. Skipped where no CUDA device exists (CI); run on a
GPU machine (bench/gpu_rollout.sh)."""
import numpy as np
import pytest
import warp as wp

from gsl_mujoco.config import ForwardConfig, MLEConfig, ParticleFilterConfig, PlumeConfig, SensorConfig
from gsl_mujoco.estimation.forward import ForwardModel
from gsl_mujoco.estimation.mle import MLE
from gsl_mujoco.estimation.particle_filter_device import DeviceParticleFilter
from gsl_mujoco.warp_util import init_warp
from test_mle import survey

init_warp()
pytestmark = pytest.mark.skipif(not wp.is_cuda_available(), reason="no CUDA device")
PLUME, WARP = PlumeConfig(), ForwardConfig(backend="warp")


def test_mle_search_on_cuda_finds_the_cpu_estimates():
    """float32 kernels on two devices differ in the last bits, so an estimate may move by a fine
    cell where two hypotheses nearly tie; nearly all are the same."""
    src, wind, path = survey(16, seed=5)
    model, estimates = ForwardModel(PLUME), []
    for device in ("cpu", "cuda"):
        mle = MLE(MLEConfig(alpha=0.0, window=len(path)), PLUME, 16, forward_cfg=WARP, device=device)
        rng = np.random.default_rng(1)
        for r in path:
            mle.add(model.at(r[:, None], wind, src)[:, 0] + SensorConfig().bias + 3e-4 * rng.normal(size=16), r, wind)
        estimates.append(mle.estimate()[0])
    same = np.all(np.abs(estimates[0] - estimates[1]) <= mle.fine_spacing + 1e-9, axis=1)
    assert same.mean() >= 0.9, np.abs(estimates[0] - estimates[1])


def test_particle_filter_on_cuda_follows_the_cpu_one():
    """The same Philox draws on both devices; without resampling the weights agree to float32
    round-off of the forward kernel, and the estimates after resamplings stay close."""
    src, wind, path = survey(4, seed=2)
    model, runs = ForwardModel(PLUME), []
    for device, threshold in (("cpu", 0.0), ("cuda", 0.0), ("cpu", 0.5), ("cuda", 0.5)):
        pf = DeviceParticleFilter(ParticleFilterConfig(particles=1000, ess_threshold=threshold), PLUME, 4,
                                  seed=3, device=device)
        for r in path[:120]:
            pf.update(model.at(r[:, None], wind, src)[:, 0] + SensorConfig().bias, r, wind)
        runs.append((pf.weights, pf.estimate))
    np.testing.assert_allclose(runs[1][0], runs[0][0], rtol=1e-3, atol=1e-12)
    np.testing.assert_allclose(runs[3][1], runs[2][1], atol=2.0)


def test_planner_wind_filter_and_sensor_on_cuda_follow_the_cpu_ones():
    """The EMGR planner (same choices, velocities to float32 round-off of the kernel), the wind filter
    (float64 sums) and the sensor's Philox noise (the same counter bits; the normal transform's log
    and cos differ between the CPU's and CUDA's maths libraries in the last ulp: 3e-15 relative on an
    H100 in session 18) on both devices."""
    import torch

    from gsl_mujoco.config import EMGRConfig
    from gsl_mujoco.estimation.fractional import DeviceFractionalWindFilter
    from gsl_mujoco.planning.emgr_device import DeviceEMGRPlanner
    from gsl_mujoco.sensing import Sensor

    rng = np.random.default_rng(4)
    n = 64
    theta = np.stack([rng.uniform(40, 200, n), rng.uniform(20, 100, n), rng.uniform(0, 10, n)], 1)
    wind = np.stack([rng.uniform(0.5, 2.5, n), rng.uniform(-1, 1, n), np.zeros(n)], 1)
    r = np.clip(theta + np.stack([rng.uniform(-10, 60, n), rng.uniform(-20, 20, n), rng.uniform(4, 15, n)], 1),
                (0, 0, 4), (256, 128, 60))
    out = {}
    for device in ("cpu", "cuda"):
        model = ForwardModel(PLUME, WARP, device)
        planner = DeviceEMGRPlanner(EMGRConfig(), (256, 128, 128), (4, 60), model.device)
        wind_t = torch.as_tensor(wind, device=model.device)
        v = planner.velocity(lambda p, t: model.predict_on_device(p, wind_t, t), r, theta, None)
        filt = DeviceFractionalWindFilter(-0.4, 50, n, model.device)
        winds = [filt.update(wind + 0.1 * k) for k in range(60)]
        noise = Sensor(SensorConfig(), n, seed=3, device=model.device).measure(np.zeros((n, 5)))
        out[device] = (v, planner.choice.cpu().numpy(), np.array(winds), noise)
    assert (out["cuda"][1] == out["cpu"][1]).mean() >= 0.95
    same = out["cuda"][1] == out["cpu"][1]
    np.testing.assert_allclose(out["cuda"][0][same], out["cpu"][0][same], rtol=1e-4, atol=1e-6)
    np.testing.assert_allclose(out["cuda"][2], out["cpu"][2], rtol=1e-12)
    np.testing.assert_allclose(out["cuda"][3], out["cpu"][3], rtol=1e-13, atol=0)


def test_kl_detector_on_cuda_follows_the_cpu_one():
    """window_mismatch with the predictions and the KL on the card: the scores of the CPU's (float32
    forward kernels differ in the last bits; the softmax turns that into ~1e-6 relative)."""
    from gsl_mujoco.config import KLConfig
    from gsl_mujoco.estimation.kl import window_mismatch

    src, wind, path = survey(16, seed=7)
    model, cfg = ForwardModel(PLUME), KLConfig()
    mle = MLE(MLEConfig(alpha=0.0, window=len(path)), PLUME, 16)
    for r in path:
        mle.add(model.at(r[:, None], wind, src)[:, 0], r, wind)
    theta = src + np.random.default_rng(2).normal(0.0, 5.0, src.shape)
    scores = [window_mismatch(mle.newest(np.arange(16), cfg.buffer), theta, ForwardModel(PLUME, WARP, device), cfg)
              for device in ("cpu", "cuda")]
    assert scores[0].max() > 0.05
    np.testing.assert_allclose(scores[1], scores[0], rtol=1e-4, atol=1e-9)


def test_a_warp_backend_mission_runs_on_cuda():
    """The closed loop with the estimators on the card: finite states and rewards, drones that track,
    and a plume world's seed that changes only its own drones (needs MuJoCo: skipped with Warp alone,
    bench/gpu_estimators.sh)."""
    pytest.importorskip("mujoco")
    from gsl_mujoco.mission import Mission

    plume = PlumeConfig(grid=(32, 16, 16), puff_capacity=256)
    actions = np.random.default_rng(3).uniform(-1, 1, size=(250, 4, 3))
    runs = []
    for seeds in ([10, 20], [10, 21]):
        m = Mission("stage1", nplume=2, drones_per_plume=2, seeds=seeds, autoreset=False, plume_cfg=plume,
                    device="cuda", autonomy_overrides={"forward.backend": "warp"})
        obs = [m.reset()]
        for a in actions:
            o, reward, *_ = m.step(a)
            assert np.all(np.isfinite(o)) and np.all(np.isfinite(reward))
            obs.append(o)
        runs.append(np.array(obs))
    np.testing.assert_array_equal(runs[0][:, :2], runs[1][:, :2])
    assert not np.allclose(runs[0][:, 2:], runs[1][:, 2:])
