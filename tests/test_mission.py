"""The batched Mission and its gymnasium vector env: equal to the single env, worlds independent,
episode rules, SAME_STEP autoreset, shared plumes."""
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env  # noqa: F401  (single env checked in test_gym_env)

from gsl_mujoco import suite
from gsl_mujoco.config import ConfigError, PlumeConfig, SensorConfig, stage_config
from gsl_mujoco.envs.vector import GSLVectorEnv
from gsl_mujoco.mission import Mission

FAST_PLUME = PlumeConfig(grid=(16, 8, 8), sor_iterations=4, puff_capacity=128)


def rollout(mission, actions):
    obs = [mission.reset()]
    for a in actions:
        obs.append(mission.step(a)[0])
    return np.array(obs)


def test_batched_mission_with_one_world_equals_the_single_env_step_for_step():
    """The dm_control task draws its episode seed from its RandomState; the same seed given to a
    one-world Mission reproduces the episode exactly."""
    env = suite.load("gsl", "stage1", task_kwargs={"random": 5, "plume_config": FAST_PLUME})
    rng = np.random.default_rng(0)
    actions = rng.uniform(-1, 1, size=(30, 1, 3))
    ts = env.reset()
    single = [np.concatenate(list(ts.observation.values()))]
    for a in actions:
        single.append(np.concatenate(list(env.step(a[0]).observation.values())))
    seed = env.task.context.seed
    m = Mission("stage1", nplume=1, seed=seed, autoreset=False, plume_cfg=FAST_PLUME)
    batched = rollout(m, actions)
    np.testing.assert_allclose(batched[:, 0], np.array(single, np.float32), rtol=0, atol=1e-6)


def test_worlds_do_not_leak_into_each_other():
    rng = np.random.default_rng(1)
    actions = rng.uniform(-1, 1, size=(25, 2, 3))
    a = rollout(Mission("stage2", nplume=2, seeds=[10, 20], autoreset=False, plume_cfg=FAST_PLUME), actions)
    b = rollout(Mission("stage2", nplume=2, seeds=[10, 21], autoreset=False, plume_cfg=FAST_PLUME), actions)
    np.testing.assert_array_equal(a[:, 0], b[:, 0])          # world 0 untouched by world 1's seed
    assert not np.allclose(a[:, 1], b[:, 1])
    with pytest.raises(ConfigError, match="one per plume world"):
        Mission("stage1", nplume=2, seeds=[1, 2, 3], plume_cfg=FAST_PLUME)


@pytest.mark.parametrize("backend", ["numpy", "warp"])
def test_a_drone_starting_an_episode_leaves_the_other_drones_streams_alone(backend):
    """Autoreset starts new episodes of the drones whose episode ended; they alone draw (spawn, seeds,
    first reading), so the next episode of another drone is the same however often the first
    restarted before it (drone 0 restarts 0 or 3 times, then drone 1 restarts and both fly)."""
    runs = []
    for restarts in (0, 3):
        m = Mission("stage1", nplume=2, seeds=[10, 20], plume_cfg=FAST_PLUME,
                    autonomy_overrides={"forward.backend": backend})
        m.reset()
        for _ in range(restarts):
            m._start(np.array([0]), m._spawn(0)[None])
        m._start(np.array([1]), m._spawn(1)[None])
        obs = [m.step(np.full((2, 3), 0.3))[0] for _ in range(10)]
        runs.append(np.array(obs))
    np.testing.assert_array_equal(runs[0][:, 1], runs[1][:, 1])
    assert not np.array_equal(runs[0][:, 0], runs[1][:, 0])


def test_with_the_warp_backend_the_estimators_run_on_the_device_and_worlds_stay_apart():
    """forward.backend 'warp': the MLE's search and the particle filter (with the W1 reward) on the
    plume's device; the drones track and earn W1 rewards, and a plume world's seed changes only its
    own drones."""
    actions = np.random.default_rng(3).uniform(-1, 1, size=(300, 4, 3))
    runs = []
    for seeds in ([10, 20], [10, 21]):
        m = Mission("stage1", nplume=2, drones_per_plume=2, seeds=seeds, autoreset=False, plume_cfg=FAST_PLUME,
                    autonomy_overrides={"forward.backend": "warp"})
        assert type(m.onboard.pf).__name__ == "DeviceParticleFilter"
        obs, w1 = [m.reset()], []
        for a in actions:
            o, reward, *_, info = m.step(a)
            obs.append(o)
            w1.append(info["reward_terms"]["w1"])
            assert np.all(np.isfinite(o)) and np.all(np.isfinite(reward))
        runs.append(np.array(obs))
    print("tracking drones at the end:", int((info["phase"] == 1).sum()), "W1 rewards > 0:", int((np.array(w1) > 0).sum()))
    assert (np.array(w1) > 0).sum() > 0
    np.testing.assert_array_equal(runs[0][:, :2], runs[1][:, :2])
    assert not np.allclose(runs[0][:, 2:], runs[1][:, 2:])


def test_a_world_of_a_batched_mission_replays_alone_from_its_seed_sequence_child():
    """What bench rollout's batched-vs-separate comparison relies on: one-world Missions seeded
    with the children of SeedSequence(seed) step, under the same actions, exactly as the worlds of
    one Mission seeded with `seed` (for p > 0 until the search's first Levy leg, whose stream takes
    the world's index too)."""
    actions = np.random.default_rng(2).uniform(-1, 1, size=(25, 3, 3))
    batched = rollout(Mission("stage1", nplume=3, seed=7, autoreset=False, plume_cfg=FAST_PLUME), actions)
    children = np.random.SeedSequence(7).spawn(3)
    for p, child in enumerate(children):
        alone = rollout(Mission("stage1", nplume=1, seeds=[child], autoreset=False, plume_cfg=FAST_PLUME),
                        actions[:, p:p + 1])
        np.testing.assert_array_equal(alone[:, 0], batched[:, p])
    # a SeedSequence is not used up: the same objects seed the same worlds again
    again = rollout(Mission("stage1", nplume=3, seeds=children, autoreset=False, plume_cfg=FAST_PLUME), actions)
    np.testing.assert_array_equal(again, batched)


def test_overlapping_the_plume_step_changes_nothing_bit_for_bit():
    """overlap_plume starts the plume's next step before the autonomy, the rewards and the respawns
    (Stage 3: the source drifts), which must still read the plume the sensor saw: episodes that end,
    respawns and a plume re-sampling mid-run give the same outputs as the plain order."""
    actions = np.random.default_rng(4).uniform(-1, 1, size=(70, 4, 3))
    task = stage_config("stage3").replace(search_steps=25, tracking_steps=20, plume_warmup_steps=60)
    runs = []
    for overlap in (False, True):
        m = Mission(task, nplume=2, drones_per_plume=2, seed=7, plume_period=45, plume_cfg=FAST_PLUME,
                    overlap_plume=overlap)
        out = [m.reset()]
        for a in actions:
            obs, reward, terminated, truncated, info = m.step(a)
            out += [obs, reward, terminated, truncated, info["final_obs"], info["theta_hat"], m.source]
        assert m.plume.in_flight == overlap
        runs.append(out)
    ended = sum(np.sum(x) for x in runs[0][3::7]) + sum(np.sum(x) for x in runs[0][4::7])
    assert ended >= 8                                  # time-outs, respawns and the re-sampling at step 45
    for a, b in zip(*runs):
        np.testing.assert_array_equal(a, b)


def test_shared_plume_gives_every_drone_the_same_gas_and_source():
    m = Mission("stage1", nplume=2, drones_per_plume=3, seed=4, autoreset=False, plume_cfg=FAST_PLUME)
    m.reset()
    assert m.nworld == 6 and list(m.plume_of) == [0, 0, 0, 1, 1, 1]
    np.testing.assert_array_equal(m.source[0], m.source[2])
    assert not np.allclose(m.source[0], m.source[3])
    spawns = m.vehicle.position
    assert len({tuple(p) for p in spawns[:3]}) == 3          # drones of one plume start apart
    # the same point in the same plume world reads the same concentration for every drone
    probe = np.repeat(m.source[:1] + [5.0, 0.0, 0.0], 6, axis=0)
    c = m.concentration_at_drones(probe)
    assert c[0] == c[1] == c[2]


def test_rules_success_collision_and_frozen_worlds():
    m = Mission("stage1", nplume=2, seed=3, autoreset=False, plume_cfg=FAST_PLUME)
    m.reset()
    pos = m.vehicle.position
    pos[0] = m.source[0] + [0.0, 0.0, 1.0]                      # at the source: success
    pos[1] = m.obstacles[1, 0, :3]                              # inside an obstacle: collision
    m.vehicle.reset(pos, np.zeros(2, np.int64))
    _, reward, term, trunc, info = m.step(np.zeros((2, 3)))
    assert list(info["outcome"]) == ["success", "collision"] and term.all() and not trunc.any()
    assert m.all_done and list(m.outcome) == ["success", "collision"]
    r_before = m.vehicle.position
    _, reward, term, _, info = m.step(np.ones((2, 3)))           # ended worlds are frozen
    np.testing.assert_allclose(m.vehicle.position, r_before, atol=0.05 * 0.1 + 1e-12)
    assert not term.any() and np.all(reward == 0.0) and not info["live"].any()


def test_search_budget_ends_an_undetected_episode_as_timeout():
    m = Mission("stage2", nplume=1, seed=0, autoreset=False, plume_cfg=FAST_PLUME)
    m.task = m.task.replace(search_steps=3)
    m.reset()
    flags = [m.step(np.zeros((1, 3)))[3][0] for _ in range(3)]
    assert flags == [False, False, True] and m.outcome[0] == "timeout"


def test_vector_env_same_step_autoreset_and_learn_mask():
    env = GSLVectorEnv("stage1", num_plumes=2, drones_per_plume=2, seed=0, plume_period=6, plume_cfg=FAST_PLUME)
    assert env.num_envs == 4
    obs, _ = env.reset(seed=0)
    assert env.observation_space.contains(obs)
    for k in range(6):
        obs, rew, term, trunc, info = env.step(env.action_space.sample())
        assert env.observation_space.contains(obs) and rew.shape == (4,)
        assert info["executed_action"].shape == (4, 3) and np.all(np.abs(info["executed_action"]) <= 1.0 + 1e-6)
        assert not np.any(info["learn_mask"] & (info["phase"] == 0))
    # the plume period ran out at step 6: every episode was cut (truncated) and restarted
    assert trunc.all() and list(info["outcome"]) == ["resampled"] * 4
    assert info["_final_obs"].all() and not np.allclose(info["final_obs"], obs)
    assert env.mission.steps.max() == 0


def test_vector_env_is_reproducible_per_seed():
    def run(seed):
        env = GSLVectorEnv("stage2", num_plumes=2, seed=seed, plume_cfg=FAST_PLUME)
        out = [env.reset(seed=seed)[0]]
        for a in np.random.default_rng(2).uniform(-1, 1, (5, 2, 3)):
            out.append(env.step(a)[0])
        return np.array(out)

    np.testing.assert_array_equal(run(7), run(7))
    assert not np.allclose(run(7), run(8))


def test_two_worker_processes_give_the_same_rollout_as_one():
    actions = np.random.default_rng(3).uniform(-1, 1, (8, 4, 3))

    def run(workers):
        env = GSLVectorEnv("stage1", num_plumes=2, drones_per_plume=2, seed=5, workers=workers, plume_cfg=FAST_PLUME)
        out = [env.reset(seed=5)[0]]
        rewards = []
        for a in actions:
            obs, rew, *_ = env.step(a)
            out.append(obs)
            rewards.append(rew)
        env.close()
        return np.array(out), np.array(rewards)

    (o1, r1), (o2, r2) = run(1), run(2)
    np.testing.assert_array_equal(o1, o2)
    np.testing.assert_array_equal(r1, r2)


def test_quadrotor_mission_builds_its_scene_and_flies():
    m = Mission("stage1", nplume=2, vehicle="quadrotor", seed=1, autoreset=False, plume_cfg=FAST_PLUME)
    m.reset()
    r0 = m.vehicle.position
    for _ in range(10):
        m.step(np.zeros((2, 3)))                   # Phase 0: the search flies both drones
    assert np.all(np.linalg.norm(m.vehicle.position - r0, axis=1) > 1.0)


def test_make_vec_builds_the_batched_vector_env():
    import gymnasium

    import gsl_mujoco.envs  # noqa: F401  (registers the ids)

    vec = gymnasium.make_vec("gsl_mujoco/GSL-Stage1-v0", num_envs=4, vectorization_mode="vector_entry_point",
                             drones_per_plume=2, plume_cfg=FAST_PLUME)
    assert isinstance(vec, GSLVectorEnv) and vec.num_envs == 4 and vec.mission.nplume == 2
    obs, _ = vec.reset(seed=0)
    assert obs.shape == (4, 15)
    assert vec.step(vec.action_space.sample())[1].shape == (4,)


def test_the_leak_is_under_way_when_the_drone_starts():
    """reset() runs the plume for plume_warmup_steps first: puffs have drifted downwind, so the
    concentration 30 m downwind of the source is well above the detection threshold at step 0;
    without the warm-up nothing has been released yet."""
    sensor = SensorConfig()
    conc = {}
    for warmup in (0, 300):
        m = Mission(stage_config("stage1", plume_warmup_steps=warmup), nplume=1, seed=5, autoreset=False,
                    plume_cfg=FAST_PLUME)
        m.reset()
        assert m.plume.steps == warmup
        wind = m.plume.wind_at(m.source[:, None, :] + [0.0, 0.0, 20.0])[0, 0]
        downwind = m.source[0] + 30.0 * wind / np.linalg.norm(wind)
        box = downwind + np.stack(np.meshgrid(*[np.linspace(-8, 8, 5)] * 2 + [np.linspace(0, 30, 7)],
                                              indexing="ij"), -1).reshape(-1, 3)
        conc[warmup] = m.plume.concentration(box[None])[0].max()
    assert conc[0] == 0.0 and conc[300] > 10 * sensor.detection_threshold, conc


def _thread_setting(_):
    import os

    return os.environ.get("OPENBLAS_NUM_THREADS"), os.environ.get("MKL_NUM_THREADS")


def test_worker_processes_start_single_threaded_and_the_parent_keeps_its_environment(monkeypatch):
    import multiprocessing as mp
    import os

    from gsl_mujoco.envs.workers import ONE_THREAD, child_environment

    monkeypatch.delenv("OPENBLAS_NUM_THREADS", raising=False)
    monkeypatch.setenv("MKL_NUM_THREADS", "3")                 # a user's own choice is kept
    with child_environment(ONE_THREAD), mp.get_context("spawn").Pool(1) as pool:
        child = pool.map(_thread_setting, [0])[0]
    assert child == ("1", "3")
    assert "OPENBLAS_NUM_THREADS" not in os.environ and os.environ["MKL_NUM_THREADS"] == "3"


def test_a_worker_takes_its_next_command_while_polling_and_after_it_blocks():
    """_next_command polls the pipe for spin_s, then blocks: a command sent during the spin, one sent
    after it, and the parent's end (EOFError) all reach the worker."""
    import multiprocessing as mp
    import threading
    import time

    from gsl_mujoco.envs.workers import _next_command

    parent, child = mp.Pipe()
    parent.send(("step", 1))
    assert _next_command(child, spin_s=1.0) == ("step", 1)
    timer = threading.Timer(0.2, parent.send, args=(("reset", None),))
    timer.start()
    t0 = time.perf_counter()
    assert _next_command(child, spin_s=0.01) == ("reset", None)        # sent after the spin ended
    assert time.perf_counter() - t0 >= 0.15
    parent.close()
    with pytest.raises(EOFError):
        _next_command(child, spin_s=0.01)
