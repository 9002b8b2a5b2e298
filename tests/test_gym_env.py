"""Gymnasium envs: registration, check_env, spaces, seeding, and ends that match the dm_env task."""
import warnings

import gymnasium
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from gsl_mujoco.config import PlumeConfig
from gsl_mujoco.envs import ENV_IDS, register_envs
from gsl_mujoco.envs.gsl_env import GSLEnv

FAST_PLUME = PlumeConfig(grid=(16, 8, 8), sor_iterations=4, puff_capacity=128)


def test_ids_are_registered_by_the_entry_point_and_idempotently():
    assert set(ENV_IDS) == {"gsl_mujoco/GSL-Stage1-v0", "gsl_mujoco/GSL-Stage2-v0", "gsl_mujoco/GSL-Stage3-v0"}
    with warnings.catch_warnings():
        warnings.simplefilter("error")       # re-registering would warn "Overriding environment"
        register_envs()
        register_envs()
    for env_id in ENV_IDS:
        spec = gymnasium.spec(env_id)
        assert spec.max_episode_steps == 3000
    env = gymnasium.make("gsl_mujoco.envs:gsl_mujoco/GSL-Stage2-v0", plume_config=FAST_PLUME)
    assert env.unwrapped.task.cfg.name == "stage2"


@pytest.mark.parametrize("env_id", sorted(ENV_IDS))
def test_check_env_passes(env_id):
    env = gymnasium.make(env_id, render_mode="rgb_array", width=64, height=48, plume_config=FAST_PLUME)
    check_env(env.unwrapped, skip_render_check=False)
    env.close()


def test_spaces_and_metadata():
    env = GSLEnv("stage1", plume_config=FAST_PLUME)
    assert env.metadata["render_modes"] == ["rgb_array"] and "human" not in env.metadata["render_modes"]
    assert env.action_space.shape == (3,) and env.action_space.dtype == np.float32
    assert np.all(env.action_space.low == -1) and np.all(env.action_space.high == 1)
    assert env.observation_space.shape == (15,) and env.observation_space.dtype == np.float32
    obs, info = env.reset(seed=0)
    assert obs.dtype == np.float32 and env.observation_space.contains(obs)
    r = env.task.mission.vehicle.position[0]
    np.testing.assert_allclose(obs[:3], r / (256.0, 128.0, 128.0), rtol=1e-6)
    assert set(info) >= {"outcome", "distance_to_source"} and info["outcome"] is None
    assert info["distance_to_source"] == pytest.approx(np.linalg.norm(r - env.task.context.source))
    with pytest.raises(ValueError, match="render_mode"):
        GSLEnv("stage1", render_mode="human", plume_config=FAST_PLUME)


def test_reset_seed_gives_the_same_episode():
    env = GSLEnv("stage2", plume_config=FAST_PLUME)
    runs = []
    for seed in (11, 11, 12):
        obs = [env.reset(seed=seed)[0]]
        for a in ((1, 0, 0), (0, 1, 0), (0, 0, -1)):
            obs.append(env.step(np.array(a, np.float32))[0])
        runs.append(np.array(obs))
    np.testing.assert_array_equal(runs[0], runs[1])
    assert not np.allclose(runs[0], runs[2])


def test_truncation_and_termination_match_the_dm_env():
    env = GSLEnv("stage1", plume_config=FAST_PLUME, environment_kwargs={"time_limit": 0.3})
    env.reset(seed=0)
    flags = [env.step(np.zeros(3, np.float32))[2:4] for _ in range(3)]
    assert flags == [(False, False), (False, False), (False, True)]
    assert env.task.outcome == "timeout"

    env = GSLEnv("stage1", plume_config=FAST_PLUME)
    env.reset(seed=0)
    source = env.task.context.source
    env.task.mission.vehicle.reset((source + [0.0, 0.0, 2.0])[None], np.zeros(1, np.int64))
    _, reward, terminated, truncated, info = env.step(np.zeros(3, np.float32))
    assert terminated and not truncated and info["outcome"] == "success"
    assert info["distance_to_source"] < 5.0
