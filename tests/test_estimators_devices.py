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
