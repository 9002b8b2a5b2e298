"""The onboard stack (autonomy.Onboard): which estimate drives the planner once the plume is lost."""
import dataclasses

import numpy as np

from gsl_mujoco.autonomy import AutonomyConfig, Onboard
from gsl_mujoco.config import PlumeConfig, SensorConfig, SupervisorConfig

PLUME = PlumeConfig()
SENSOR = SensorConfig()


def fly_into_and_out_of_the_plume(pf_fusion: str):
    """Two drones survey a synthetic mean plume (detections), then read nothing for 260 steps
    (the MLE's 200-sample window then holds no detection). Returns the stack and a log per step."""
    cfg = AutonomyConfig(supervisor=SupervisorConfig(pf_fusion=pf_fusion))
    onboard = Onboard(PLUME, nworld=2, method="emgr-pf-kl", cfg=cfg)
    src = np.array([[100.0, 60.0, 4.0], [150.0, 40.0, 8.0]])
    wind = np.array([[1.5, 0.0, 0.0], [1.5, 0.3, 0.0]])
    onboard.reset(src + [30.0, 0.0, 2.0])
    rng = np.random.default_rng(0)
    log = []
    for k in range(320):
        r = src + [10.0 + 20.0 * (k % 3), 12.0 * np.sin(0.3 * k), 2.0]
        if k < 60:
            y = onboard.forward.at(r[:, None], wind, src)[:, 0]
        else:
            y = np.zeros(2)
        y = y + SENSOR.bias + SENSOR.noise_std * 0.1 * rng.normal(size=2)
        onboard.perceive(r, wind, y)
        log.append(dict(valid=onboard.mle.valid.copy(), theta_mle=onboard.mle.theta.copy(),
                        theta_hat=onboard.theta_hat.copy(), w_fuse=onboard.w_fuse.copy(),
                        phase=onboard.phase.copy()))
    return onboard, log


def test_mle_valid_fusion_holds_the_last_valid_mle_once_the_plume_is_lost():
    _, gated = fly_into_and_out_of_the_plume("mle_valid")
    _, paper = fly_into_and_out_of_the_plume("phase1")
    assert all(np.all(s["phase"] == 1) for s in gated[60:])           # tracking all along
    lost = [k for k, s in enumerate(gated) if s["phase"].all() and not s["valid"].any()]
    assert lost and lost[0] > 200 and lost[-1] == len(gated) - 1       # the window emptied of detections
    for k in lost:                                                    # gated: theta_hat = the held MLE
        assert np.all(gated[k]["w_fuse"] == 0.0)
        np.testing.assert_array_equal(gated[k]["theta_hat"], gated[k]["theta_mle"])
    held = gated[lost[0] - 1]["theta_mle"]
    np.testing.assert_array_equal(gated[-1]["theta_hat"], held)       # and it no longer moves
    # while the plume was tracked both rules fuse alike; after it is lost, phase1 still fuses the PF
    both_valid = [k for k in range(60, lost[0]) if gated[k]["valid"].all()]
    assert len(both_valid) > 100
    for k in both_valid:
        np.testing.assert_array_equal(gated[k]["theta_hat"], paper[k]["theta_hat"])
    assert max(paper[k]["w_fuse"].max() for k in lost) > 0.5


def test_pf_fusion_choice_is_validated():
    import pytest

    from gsl_mujoco.config import ConfigError
    with pytest.raises(ConfigError, match="pf_fusion = 'sometimes' is not one of"):
        dataclasses.replace(SupervisorConfig(), pf_fusion="sometimes")
