"""The dm_control suite of the gsl domain: dm_env conformance, seeding, episode ends, hooks, reward.

A coarse plume grid keeps the tests fast; the task logic does not depend on the grid size."""
import collections

import dm_env
import numpy as np
import pytest
from dm_env import specs

from gsl_mujoco import suite
from gsl_mujoco.state import STATE_NAMES
from gsl_mujoco.config import ConfigError, PlumeConfig, RewardConfig
from gsl_mujoco.tasks import gsl

FAST_PLUME = PlumeConfig(grid=(16, 8, 8), sor_iterations=4, puff_capacity=128)


def load(task="stage1", random=0, env_kwargs=None, **kw):
    kw.setdefault("plume_config", FAST_PLUME)
    return suite.load("gsl", task, task_kwargs={"random": random, **kw}, environment_kwargs=env_kwargs)


def run_until_last(env, action=np.zeros(3), max_steps=600):
    env.reset()
    for k in range(max_steps):
        ts = env.step(action)
        if ts.last():
            return ts, k + 1
    raise AssertionError(f"episode did not end in {max_steps} steps")


def test_all_tasks_and_names():
    assert suite.ALL_TASKS == (("gsl", "stage1"), ("gsl", "stage2"), ("gsl", "stage3"))
    assert set(gsl.SUITE) == {"stage1", "stage2", "stage3"}
    with pytest.raises(ConfigError, match=r"domain_name = 'cartpole' is not one of \['gsl'\]"):
        suite.load("cartpole", "stage1")
    with pytest.raises(ConfigError, match=r"stage9.*\['stage1', 'stage2', 'stage3'\]"):
        suite.load("gsl", "stage9")
    with pytest.raises(ConfigError, match="vehicle"):
        load(vehicle="helicopter")
    with pytest.raises(ConfigError, match="control_timestep"):
        load(env_kwargs={"control_timestep": 0.05})


@pytest.mark.parametrize("domain, task", suite.ALL_TASKS)
def test_dm_env_conformance(domain, task):
    env = suite.load(domain, task, task_kwargs={"random": 1, "plume_config": FAST_PLUME})
    assert isinstance(env, dm_env.Environment)
    aspec = env.action_spec()
    assert isinstance(aspec, specs.BoundedArray) and aspec.shape == (3,)
    np.testing.assert_array_equal(aspec.minimum, -1.0)
    np.testing.assert_array_equal(aspec.maximum, 1.0)
    ospec = env.observation_spec()
    assert list(ospec) == list(gsl.OBSERVATIONS)
    assert sum(s.shape[0] for s in ospec.values()) == len(STATE_NAMES) == 15
    ts = env.reset()
    assert ts.step_type == dm_env.StepType.FIRST and ts.reward is None and ts.discount is None
    steps = [ts] + [env.step(aspec.generate_value() + 0.5) for _ in range(3)]
    for k, ts in enumerate(steps):
        assert isinstance(ts.observation, collections.OrderedDict)
        assert list(ts.observation) == list(ospec)
        for name, spec in ospec.items():
            value = ts.observation[name]
            assert value.shape == spec.shape and value.dtype == spec.dtype
            spec.validate(value)
        if k:
            assert ts.step_type == dm_env.StepType.MID
            assert isinstance(ts.reward, float) and ts.discount == 1.0
    assert env.control_timestep() == pytest.approx(0.1)
    assert env.task.step_limit == 3000     # (T_s + T_max) control steps


def observations(env, seed_actions=5, n=4):
    rng = np.random.default_rng(seed_actions)
    out = [np.concatenate(list(env.reset().observation.values()))]
    for _ in range(n):
        out.append(np.concatenate(list(env.step(rng.uniform(-1, 1, 3)).observation.values())))
    return np.array(out)


def test_seeded_episodes_repeat_and_differ():
    a = load("stage2", random=3)
    b = load("stage2", random=3)
    c = load("stage2", random=4)
    oa, ob, oc = observations(a), observations(b), observations(c)
    np.testing.assert_array_equal(oa, ob)
    np.testing.assert_array_equal(a.task.context.path[0], b.task.context.path[0])
    assert not np.allclose(oa, oc) and not np.allclose(a.task.context.path[0], c.task.context.path[0])


def test_new_episode_each_reset():
    env = load("stage2", random=0)
    env.reset()
    first = env.task.context.path[0].copy()
    env.reset()
    assert not np.allclose(first, env.task.context.path[0])


def test_time_limit_truncates_with_discount_one():
    env = load(env_kwargs={"time_limit": 0.5})
    ts, n = run_until_last(env)
    assert n == 5 and ts.step_type == dm_env.StepType.LAST and ts.discount == 1.0
    assert env.task.outcome == "timeout"
    assert env.step(np.zeros(3)).first()   # the next step starts a new episode


def teleport(env, position):
    """Put the drone at `position` (the rules are then checked on the next step)."""
    m = env.task.mission
    m.vehicle.reset(np.asarray(position, float)[None], np.zeros(1, np.int64))


def test_collision_with_an_obstacle_terminates_with_discount_zero():
    env = load()
    env.reset()
    m = env.task.mission
    centre = m.obstacles[0, 0, :3]
    teleport(env, centre)                   # inside the sphere: the barrier cannot help any more
    ts = env.step(np.zeros(3))
    assert ts.last() and ts.discount == 0.0 and env.task.outcome == "collision"
    assert ts.reward < -RewardConfig().R_c + RewardConfig().R_cl + 1e-9


def test_success_terminates_with_discount_zero():
    env = load("stage2", random=2)
    env.reset()
    source = env.task.mission.source[0]
    teleport(env, source + np.array([0.0, 0.0, 1.0]))
    ts = env.step(np.zeros(3))
    assert ts.last() and ts.discount == 0.0 and env.task.outcome == "success"
    assert env.task.distance_to_source() < 5.0
    assert ts.reward > RewardConfig().R_plus - RewardConfig().R_cl


def test_kinematic_pose_is_the_physics_pose():
    env = load()
    env.reset()
    for k in range(1, 4):
        env.step(np.array([1.0, -1.0, 0.5]))
        np.testing.assert_allclose(env.physics.drone_position(), env.task.mission.vehicle.position[0])
        assert env.physics.time() == pytest.approx(0.1 * k)


def test_quadrotor_flies_in_the_physics_data():
    env = load(vehicle="quadrotor")
    env.reset()
    assert env.physics.data.ptr is env.task.mission.vehicle.datas[0]
    p0 = env.physics.drone_position()
    for _ in range(10):
        env.step(np.zeros(3))              # Phase 0: the search flies the drone
    np.testing.assert_allclose(env.physics.drone_position(), env.task.mission.vehicle.position[0])
    assert np.linalg.norm(env.physics.drone_position() - p0) > 1.0
    assert env.physics.time() == pytest.approx(1.0)


def test_observation_follows_eq_state():
    env = load()
    ts = env.reset()
    m = env.task.mission
    obs = ts.observation
    r = m.vehicle.position[0]
    np.testing.assert_allclose(obs["position_normalised"], r / np.array([256.0, 128.0, 128.0]), rtol=1e-6)
    wind = m.wind_at_drones(m.vehicle.position)[0]
    np.testing.assert_allclose(obs["wind_normalised"], np.clip(wind / 5.0, -1, 1) / 2 + 0.5, rtol=1e-6)
    assert obs["detection"][0] in (0.0, 1.0)
    assert obs["emgr_hint"].tolist() == [0.0, 0.0, 0.0]          # no estimate yet: no planner hint


def test_stage3_source_drifts_and_the_marker_follows():
    env = load("stage3", random=0, env_kwargs={"time_limit": 2.0})
    env.reset()
    s0 = env.task.context.source.copy()
    for _ in range(15):
        env.step(np.zeros(3))
    s1 = env.task.context.source
    assert np.linalg.norm(s1 - s0) > 0.0
    np.testing.assert_allclose(env.physics.source_marker(), s1)
