import json

import gymnasium as gym
import numpy as np
import pytest
import torch
from gymnasium.vector import AutoresetMode, SyncVectorEnv

from gsl_mujoco.agents.train import Trainer, TrainSettings

SMALL_SAC = {"hidden": (32, 32), "batch_size": 32, "learning_starts": 100, "buffer_size": 5000}


def pendulum_vec(seed, n=2):
    return SyncVectorEnv([lambda: gym.make("Pendulum-v1", max_episode_steps=50) for _ in range(n)],
                         autoreset_mode=AutoresetMode.SAME_STEP)


def settings(tmp_path, total, sac=None, **kw):
    return TrainSettings(out=str(tmp_path / "run"), total_steps=total, checkpoint_every=100,
                         log_every=100, eval_every=10_000, eval_episodes=0, sac=dict(SMALL_SAC, **(sac or {})), **kw)


def test_short_run_moves_learning_signals_and_writes_artifacts(tmp_path):
    tr = Trainer(settings(tmp_path, 400), pendulum_vec)
    eta0 = tr.agent.eta
    out = tr.run(progress_bar=False)
    assert out["steps"] == 400
    # one update per stored transition once the buffer holds learning_starts (2 envs: +-2)
    assert abs(out["updates"] - (400 - SMALL_SAC["learning_starts"])) <= 2
    assert tr.agent.eta != eta0                      # temperature adapts
    run = tmp_path / "run"
    assert {"checkpoint.pt", "progress.json", "settings.json", "policy.pt"} <= {p.name for p in run.iterdir()}
    assert any((run / "tb").iterdir())
    prog = json.loads((run / "progress.json").read_text())
    assert len(prog["episodes"]) == 400 // 50      # 2 envs x 200 steps / 50-step episodes
    # Only time-outs end Pendulum episodes: they must be stored as non-terminal (bootstrapped).
    assert tr.buffer.data["terminated"][: len(tr.buffer)].sum() == 0
    assert tr.buffer.data["truncated"][: len(tr.buffer)].sum() == 400 // 50


def test_resume_continues_with_nothing_lost(tmp_path):
    Trainer(settings(tmp_path, 300), pendulum_vec).run(progress_bar=False)
    before = torch.load(tmp_path / "run" / "checkpoint.pt", weights_only=False)
    tr = Trainer(settings(tmp_path, 500), pendulum_vec, resume=True)
    assert tr.progress["steps"] == 300 and len(tr.buffer) == 300
    for k, v in before["agent"]["actor"].items():
        assert torch.equal(tr.agent.actor.state_dict()[k], v)
    out = tr.run(progress_bar=False)
    assert out["steps"] == 500 and len(tr.buffer) == 500
    assert json.loads((tmp_path / "run" / "progress.json").read_text())["resumed"] == 1


def test_resume_with_other_onboard_constants_is_a_clear_error(tmp_path):
    from gsl_mujoco.config import ConfigError

    gate = {"supervisor.pf_fusion": "mle_valid"}
    Trainer(settings(tmp_path, 100, autonomy_overrides=gate), pendulum_vec).run(progress_bar=False)
    with pytest.raises(ConfigError, match="trained with --set .*mle_valid.*, not {}"):
        Trainer(settings(tmp_path, 200), pendulum_vec, resume=True)
    assert Trainer(settings(tmp_path, 200, autonomy_overrides=gate), pendulum_vec, resume=True).progress["steps"] == 100


def test_exported_policy_carries_the_onboard_constants_it_was_trained_with(tmp_path):
    from gsl_mujoco.agents.policies import policy_constants

    gate = {"supervisor.pf_fusion": "mle_valid", "supervisor.d_sigma": 30.0}
    Trainer(settings(tmp_path, 100, autonomy_overrides=gate), pendulum_vec).run(progress_bar=False)
    assert policy_constants(tmp_path / "run" / "policy.pt") == gate
    plain = tmp_path / "plain"
    Trainer(settings(plain, 100), pendulum_vec).run(progress_bar=False)
    assert policy_constants(plain / "run" / "policy.pt") == {}


def test_resume_without_checkpoint_is_a_clear_error(tmp_path):
    with pytest.raises(FileNotFoundError, match="no checkpoint"):
        Trainer(settings(tmp_path, 10), pendulum_vec, resume=True)


def test_curriculum_init_copies_previous_policy(tmp_path):
    first = Trainer(settings(tmp_path, 200), pendulum_vec)
    first.run(progress_bar=False)
    s = settings(tmp_path, 10, init_from=str(tmp_path / "run" / "checkpoint.pt"))
    s.out = str(tmp_path / "run2")
    second = Trainer(s, pendulum_vec)
    obs = np.zeros((1, 3), dtype=np.float32)
    assert np.allclose(second.agent.act(obs, deterministic=True), first.agent.act(obs, deterministic=True))
    assert len(second.buffer) == 0


def test_warm_start_fits_the_emgr_hint():
    from gsl_mujoco.agents.sac import SACAgent
    from gsl_mujoco.agents.train import warm_start_on_hint
    from gsl_mujoco.config import SACConfig

    agent = SACAgent(15, 3, SACConfig(hidden=(64, 64)))
    states = np.random.default_rng(0).uniform(0, 1, (2000, 15)).astype(np.float32)
    states[:, 8:11] = np.random.default_rng(1).uniform(-0.9, 0.9, (2000, 3))
    states[:, 11] = 0.02                        # D_KL = 0.1 nat < delta_h: the hint is not attenuated
    mse = warm_start_on_hint(agent, states, steps=600)
    pred = agent.act(states[:200], deterministic=True)
    assert mse < 0.02 and np.mean((pred - states[:200, 8:11]) ** 2) < 0.02


def test_the_best_evaluated_policy_is_kept(tmp_path):
    """Evaluations at the start and every 100 transitions; the files hold the networks of the best."""
    scores = iter([0.2, 0.6, 0.4, 0.1])
    snapshots = []

    def evaluate(agent, episodes):
        snapshots.append({k: v.clone() for k, v in agent.actor.state_dict().items()})
        return {"success_rate": next(scores)}

    s = settings(tmp_path, 300)
    s.eval_every, s.eval_episodes = 100, 2
    tr = Trainer(s, pendulum_vec, evaluate)
    tr.run(progress_bar=False)
    assert [e["success_rate"] for e in tr.progress["evaluations"]] == [0.2, 0.6, 0.4, 0.1]
    assert [e["steps"] for e in tr.progress["evaluations"]] == [0, 100, 200, 300]
    run = tmp_path / "run"
    best_actor = torch.load(run / "policy_best.pt", weights_only=False)["actor"]
    best_agent = torch.load(run / "agent_best.pt", weights_only=False)["agent"]["actor"]
    for k, v in snapshots[1].items():                         # the 0.6 one
        assert torch.equal(best_actor[k], v) and torch.equal(best_agent[k], v)
    assert not all(torch.equal(tr.agent.actor.state_dict()[k], v) for k, v in snapshots[1].items())


def test_moving_average_and_run_report(tmp_path):
    from gsl_mujoco.agents.curves import moving, plot_curves, summarize_runs

    assert np.allclose(moving([1, 0, 1, 1], window=2), [1.0, 0.5, 0.5, 1.0])
    s = settings(tmp_path, 200)
    s.label = "stage1"
    Trainer(s, pendulum_vec).run(progress_bar=False)
    summary = summarize_runs(tmp_path / "run")
    assert list(summary) == ["stage1"]
    rec = summary["stage1"]
    assert rec["steps"] == 200 and rec["training_episodes"] == 200 // 50 and rec["wall_time_s"] > 0
    assert rec["settings"]["settings"]["total_steps"] == 200 and "hardware" in rec["settings"]
    png = plot_curves(summary, tmp_path / "curves.png")
    assert png.stat().st_size > 10_000


def test_planner_command_undoes_the_hint_attenuation():
    from gsl_mujoco.agents.policies import planner_command
    from gsl_mujoco.config import StateConfig
    from gsl_mujoco.state import emgr_hint

    cfg = StateConfig()
    v_emgr = np.array([[4.0, -2.0, 0.5], [1.0, 1.0, -1.0], [6.0, 0.0, 0.0]])
    d_kl = np.array([0.1, 1.25, 3.0])                   # [nat], all below D_max
    states = np.zeros((3, 15), np.float32)
    states[:, 8:11] = emgr_hint(v_emgr, d_kl, cfg)      # attenuated by exp(-[d - delta_h]^+)
    states[:, 11] = d_kl / cfg.d_max
    assert states[2, 8] < 0.05                            # the hint alone says "stop"
    got = planner_command(torch.as_tensor(states), cfg).numpy()
    assert np.allclose(got, v_emgr / cfg.v_max, atol=1e-5)
    assert np.allclose(planner_command(states, cfg), got, atol=1e-6)      # numpy in, numpy out


def test_void_states_follow_the_void_onset_of_the_supervisor():
    from gsl_mujoco.agents.policies import void_states
    from gsl_mujoco.config import StateConfig, SupervisorConfig
    from gsl_mujoco.state import STATE_DIM, STATE_NAMES

    n_0, n_max = SupervisorConfig().n_0, StateConfig().n_max
    states = np.zeros((4, STATE_DIM), np.float32)
    states[:, STATE_NAMES.index("n_void")] = np.array([0, n_0 - 1, n_0, n_max + 50]).clip(max=n_max) / n_max
    np.testing.assert_array_equal(void_states(states, n_0, n_max), [False, False, True, True])


class FifteenDim(gym.Wrapper):
    """Pendulum with its observation padded to the 15-D GSL state; the n_void entry cycles 0..49/200."""

    def __init__(self, env):
        super().__init__(env)
        self.observation_space = gym.spaces.Box(-10.0, 10.0, (15,), np.float32)
        self.k = 0

    def _pad(self, obs):
        self.k += 1
        out = np.zeros(15, np.float32)
        out[:3] = obs
        out[13] = (self.k % 50) / 200.0
        return out

    def reset(self, **kw):
        obs, info = self.env.reset(**kw)
        return self._pad(obs), info

    def step(self, action):
        obs, *rest = self.env.step(action)
        return (self._pad(obs), *rest)


def padded_vec(seed, n=2):
    return SyncVectorEnv([lambda: FifteenDim(gym.make("Pendulum-v1", max_episode_steps=50)) for _ in range(n)],
                         autoreset_mode=AutoresetMode.SAME_STEP)


def test_void_fraction_marks_the_void_transitions_of_the_replay(tmp_path):
    tr = Trainer(settings(tmp_path, 200, sac={"void_fraction": 0.5}), padded_vec)
    tr.run(progress_bar=False)
    stored = tr.buffer.data["obs"][: len(tr.buffer), 13] * 200
    np.testing.assert_array_equal(tr.buffer.focus[: len(tr.buffer)], stored >= 20 - 1e-3)
    assert 0 < tr.buffer.focus[: len(tr.buffer)].mean() < 1


def test_anchor_targets_are_the_planner_command_outside_voids(tmp_path):
    from gsl_mujoco.agents.policies import planner_command

    tr = Trainer(settings(tmp_path, 150, sac={"anchor_weight": 1.0}), padded_vec)
    out = tr.run(progress_bar=False)
    batch = tr._anchored(tr.buffer.sample(64))
    void = batch["obs"][:, 13].numpy() * 200 >= 20 - 1e-3
    np.testing.assert_array_equal(batch["ref_weight"].numpy(), (~void).astype(np.float32))
    torch.testing.assert_close(batch["ref_act"], planner_command(batch["obs"]).clamp(-0.999, 0.999))
    assert out["steps"] == 150
