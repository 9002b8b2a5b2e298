"""The dm_control suite of the gsl domain: dm_env conformance, seeding, episode ends, hooks, reward.

A coarse plume grid keeps the tests fast; the task logic does not depend on the grid size."""
import collections

import dm_env
import numpy as np
import pytest
from dm_env import specs

from gsl_mujoco import rewards, suite
from gsl_mujoco.config import ConfigError, PlumeConfig, RewardConfig
from gsl_mujoco.tasks import gsl

FAST_PLUME = PlumeConfig(grid=(16, 8, 8), sor_iterations=4, puff_capacity=128)


def load(task="stage1", random=0, env_kwargs=None, **kw):
    kw.setdefault("plume_config", FAST_PLUME)
    return suite.load("gsl", task, task_kwargs={"random": random, **kw}, environment_kwargs=env_kwargs)


def toward(target_fn):
    """A command_fn flying at v_max straight at target_fn(context) (3,)."""
    def command(action, ctx):
        d = target_fn(ctx) - ctx.position[0]
        return (ctx.cfg.v_max * d / max(np.linalg.norm(d), 1e-9))[None]
    return command


def nearest_obstacle(ctx):
    obs = ctx.obstacles[0, :ctx.counts[0]]
    gaps = np.linalg.norm(obs[:, :3] - ctx.position[0], axis=1) - obs[:, 3]
    return obs[np.argmin(gaps), :3]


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
    assert list(ospec) == list(gsl.BASE_OBSERVATIONS)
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


def test_seeded_episodes_repeat_and_differ():
    def first_obs(seed, n=4):
        env = load("stage2", random=seed)
        rng = np.random.default_rng(5)
        out = [np.concatenate(list(env.reset().observation.values()))]
        for _ in range(n):
            out.append(np.concatenate(list(env.step(rng.uniform(-1, 1, 3)).observation.values())))
        return np.array(out), env.task.episode

    a, ep_a = first_obs(3)
    b, ep_b = first_obs(3)
    c, ep_c = first_obs(4)
    np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(ep_a["spawn"], ep_b["spawn"])
    assert not np.allclose(a, c) and not np.allclose(ep_a["spawn"], ep_c["spawn"])


def test_new_episode_each_reset():
    env = load("stage2", random=0)
    env.reset()
    first = env.task.episode["spawn"].copy()
    env.reset()
    assert not np.allclose(first, env.task.episode["spawn"])


def test_time_limit_truncates_with_discount_one():
    env = load(env_kwargs={"time_limit": 0.5})
    ts, n = run_until_last(env)
    assert n == 5 and ts.step_type == dm_env.StepType.LAST and ts.discount == 1.0
    assert env.task.outcome == "timeout"
    assert ts.reward == pytest.approx(env.task.context.reward_terms["prog"] - 0.01 - RewardConfig().R_o)
    assert env.step(np.zeros(3)).first()   # the next step starts a new episode


def test_collision_with_an_obstacle_terminates():
    env = load(command_fn=toward(nearest_obstacle))
    ts, n = run_until_last(env)
    task = env.task
    assert task.outcome == "collision" and ts.discount == 0.0 and n < task.step_limit
    p = task.context.position[0]
    obs = task.context.obstacles[0, :task.context.counts[0]]
    assert np.min(np.linalg.norm(obs[:, :3] - p, axis=1) - obs[:, 3]) < task.cfg.drone_radius
    assert ts.reward < -RewardConfig().R_c + RewardConfig().R_cl + 1e-9


def test_ground_collision_with_the_quadrotor_terminates():
    env = load(vehicle="quadrotor", command_fn=lambda a, ctx: np.array([[0.0, 0.0, -8.0]]))
    ts, _ = run_until_last(env, max_steps=200)
    assert env.task.outcome == "collision" and ts.discount == 0.0
    assert env.task.context.position[0, 2] < env.task.cfg.drone_radius


def test_success_terminates():
    env = load("stage2", random=2, command_fn=toward(lambda ctx: ctx.source[0]))
    ts, _ = run_until_last(env)
    assert env.task.outcome == "success" and ts.discount == 0.0
    assert env.task.distance_to_source() < 5.0
    assert ts.reward > RewardConfig().R_plus - RewardConfig().R_cl


def test_kinematic_pose_is_the_physics_pose():
    env = load()
    env.reset()
    for k in range(1, 4):
        env.step(np.array([1.0, -1.0, 0.5]))
        np.testing.assert_allclose(env.physics.drone_position(), env.task.vehicle.position[0])
        assert env.physics.time() == pytest.approx(0.1 * k)
    # v = v_max a up to the disturbance |d| <= d_max = 0.05 m/s.
    v = env.task.context.velocity[0]
    assert np.linalg.norm(v - 8.0 * np.array([1.0, -1.0, 0.5])) <= 0.05 + 1e-9


def test_quadrotor_flies_in_the_physics_data():
    env = load(vehicle="quadrotor")
    env.reset()
    assert env.physics.data.ptr is env.task.vehicle.datas[0]
    p0 = env.physics.drone_position()
    for _ in range(10):
        env.step(np.array([1.0, 0.0, 0.0]))
    np.testing.assert_allclose(env.physics.drone_position(), env.task.vehicle.position[0])
    assert env.physics.drone_position()[0] - p0[0] > 2.0
    assert env.physics.time() == pytest.approx(1.0)


def test_reward_is_the_papers_step_reward():
    env = load()
    env.reset()
    r_prev = env.task.context.position.copy()
    ts = env.step(np.array([0.3, 0.2, -0.1]))
    ctx = env.task.context
    cfg = RewardConfig()
    expected = rewards.r_prog(r_prev, ctx.position, ctx.source, cfg)[0] + cfg.xi
    assert ts.reward == pytest.approx(expected)


def test_hooks_command_and_extra_observation():
    seen = []

    def command(action, ctx):
        seen.append(action.copy())
        return np.zeros((1, 3))

    spec = collections.OrderedDict(step_fraction=specs.BoundedArray((1,), np.float64, 0.0, 1.0, name="step_fraction"))
    env = load(command_fn=command, extra_observation_fn=lambda ctx: {"step_fraction": [ctx.step / 3000]},
               extra_observation_spec=spec)
    assert list(env.observation_spec()) == list(gsl.BASE_OBSERVATIONS) + ["step_fraction"]
    env.reset()
    p0 = env.task.context.position.copy()
    ts = env.step(np.array([2.0, -1.0, 0.5]))          # clipped to [-1, 1] before the hook
    np.testing.assert_array_equal(seen[0], [[1.0, -1.0, 0.5]])
    assert np.linalg.norm(env.task.context.position - p0) <= 0.05 * 0.1 + 1e-12   # only d_k moved it
    assert ts.observation["step_fraction"][0] == pytest.approx(1 / 3000)
    with pytest.raises(ConfigError, match="together"):
        load(extra_observation_fn=lambda ctx: {})


def test_observation_features_follow_eq_state():
    env = load()
    ts = env.reset()
    ctx = env.task.context
    obs = ts.observation
    np.testing.assert_allclose(obs["position_normalised"], ctx.position[0] / np.array([256.0, 128.0, 128.0]))
    np.testing.assert_allclose(obs["wind_normalised"], np.clip(ctx.wind[0] / 5.0, -1, 1) / 2 + 0.5)
    assert obs["detection"][0] == float(ctx.detected[0])
    assert obs["concentration_compressed"][0] == pytest.approx(ctx.compressed[0])


def test_stage3_source_drifts_and_the_marker_follows():
    env = load("stage3", random=0, env_kwargs={"time_limit": 2.0})
    env.reset()
    s0 = env.task.context.source.copy()
    for _ in range(15):
        env.step(np.zeros(3))
    s1 = env.task.context.source[0]
    assert np.linalg.norm(s1 - s0[0]) > 0.0
    np.testing.assert_allclose(env.physics.source_marker(), s1)
