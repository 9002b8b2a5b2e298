"""SAC (Sec. IV-C): soft Bellman target, temperature floor, tanh log-prob, Polyak, checkpoints, buffer."""
import copy
import math

import numpy as np
import pytest
import torch
from torch.distributions import Normal, TanhTransform, TransformedDistribution

from gsl_mujoco.agents import sac
from gsl_mujoco.config import ConfigError, SACConfig

torch.set_num_threads(1)
SMALL = SACConfig(hidden=(16, 16), batch_size=8, buffer_size=64, learning_starts=0)


def filled(agent, n=32, seed=0, capacity=64):
    rng = np.random.default_rng(seed)
    buf = sac.ReplayBuffer(agent.obs_dim, agent.act_dim, capacity, seed=seed)
    obs = rng.normal(size=(n, agent.obs_dim))
    buf.add(obs, rng.uniform(-1, 1, (n, agent.act_dim)), rng.normal(size=n),
            rng.normal(size=(n, agent.obs_dim)), rng.random(n) < 0.2, rng.random(n) < 0.2)
    return buf


# --- Eq. (q_target) ---
def test_soft_bellman_target_hand_computed():
    t = lambda *v: torch.tensor(v, dtype=torch.float64)
    g = sac.soft_bellman_target(rew=t(1.0, 2.0, 3.0), terminated=t(0.0, 1.0, 0.0), q1_next=t(5.0, 5.0, -1.0),
                                q2_next=t(4.0, 7.0, -2.0), logp_next=t(-1.0, 0.0, 0.5), gamma=0.9, eta=0.1)
    # 1 + 0.9 (min(5,4) + 0.1);  terminal -> R;  3 + 0.9 (-2 - 0.05)
    torch.testing.assert_close(g, t(4.69, 2.0, 1.155))


def test_agent_target_uses_min_target_critic_and_eta(monkeypatch):
    agent = sac.SACAgent(3, 2, SMALL)
    b = 4
    monkeypatch.setattr(agent.actor, "sample", lambda obs, generator=None: (torch.zeros(b, 2), torch.full((b,), -2.0)))
    agent.q1_target = lambda o, a: torch.full((b,), 3.0)
    agent.q2_target = lambda o, a: torch.full((b,), 1.0)
    rew = torch.tensor([0.5, 0.5, -1.0, 0.0])
    term = torch.tensor([0.0, 1.0, 0.0, 1.0])
    got = agent.q_target(rew, torch.zeros(b, 3), term)
    soft_v = 1.0 - agent.eta * (-2.0)
    want = rew + SMALL.gamma * (1 - term) * soft_v
    torch.testing.assert_close(got, want)
    assert got[1] == rew[1] and got[3] == rew[3]


def test_truncated_bootstraps_terminated_does_not():
    """Same agent state, same batch except the flags: truncated changes nothing, terminated does."""
    agent = sac.SACAgent(3, 1, SMALL)
    batch = filled(agent).sample(8)
    state = copy.deepcopy(agent.state_dict())   # module state_dicts hold references

    def run(**flags):
        agent.load_state_dict(state)
        return agent.update({**batch, **flags})

    none = run(terminated=torch.zeros(8), truncated=torch.zeros(8))
    trunc = run(terminated=torch.zeros(8), truncated=torch.ones(8))
    term = run(terminated=torch.ones(8), truncated=torch.zeros(8))
    assert trunc == none
    assert term["critic_loss"] != none["critic_loss"]


def test_critics_learn_a_terminal_reward():
    cfg = SACConfig(hidden=(16,), batch_size=16, critic_lr=1e-2)
    agent = sac.SACAgent(2, 1, cfg, seed=1)
    g = torch.Generator().manual_seed(0)            # a fixed batch, whatever ran before
    batch = {"obs": torch.randn(16, 2, generator=g), "act": torch.rand(16, 1, generator=g) * 2 - 1,
             "rew": torch.full((16,), 1.5), "next_obs": torch.randn(16, 2, generator=g),
             "terminated": torch.ones(16), "truncated": torch.zeros(16)}
    for _ in range(800):
        agent.update(batch)
    torch.testing.assert_close(agent.q1(batch["obs"], batch["act"]), batch["rew"], atol=0.05, rtol=0)


# --- temperature ---
def test_temperature_floor_is_hard():
    # target entropy -5 per dim, far below the initial policy's: the loss pushes eta down fast.
    cfg = SACConfig(hidden=(16,), batch_size=8, eta_init=0.05, eta_min=0.04, eta_lr=0.5, target_entropy_scale=5.0)
    agent = sac.SACAgent(3, 2, cfg)
    buf = filled(agent)
    etas = [agent.update(buf.sample(8))["eta"] for _ in range(20)]
    assert all(e >= cfg.eta_min for e in etas)
    assert agent.eta == pytest.approx(cfg.eta_min, rel=1e-6)   # it hit the floor
    assert agent.log_eta.item() == pytest.approx(math.log(cfg.eta_min), abs=1e-6)


def test_temperature_moves_toward_target_entropy():
    buf_agent = sac.SACAgent(3, 2, SMALL)
    buf = filled(buf_agent)
    # Entropy above target (-5 nats per dim) -> eta decreases.
    down = sac.SACAgent(3, 2, SACConfig(hidden=(16,), eta_lr=1e-2, target_entropy_scale=5.0))
    # A near-deterministic policy (sigma <= e^-3, entropy < -1.5 per dim) below target 0 -> eta increases.
    up = sac.SACAgent(3, 2, SACConfig(hidden=(16,), eta_lr=1e-2, target_entropy_scale=0.0,
                                      log_std_min=-6.0, log_std_max=-3.0))
    for agent, sign in ((down, -1), (up, 1)):
        eta0 = agent.eta
        stats = [agent.update(buf.sample(8)) for _ in range(5)]
        assert sign * (agent.eta - eta0) > 0
        assert sign * (agent.target_entropy - stats[-1]["entropy"]) > 0


# --- Eq. (actor) ---
def test_squash_log_prob_matches_tanh_transform():
    torch.manual_seed(0)
    mu, log_std = torch.randn(64, 3, dtype=torch.float64), torch.randn(64, 3, dtype=torch.float64) * 0.5
    x = mu + log_std.exp() * torch.randn(64, 3, dtype=torch.float64)
    x = x.clamp(-6, 6)
    ref = TransformedDistribution(Normal(mu, log_std.exp()), [TanhTransform()]).log_prob(torch.tanh(x)).sum(-1)
    torch.testing.assert_close(sac.squash_log_prob(x, mu, log_std), ref, rtol=1e-9, atol=1e-9)


def test_squash_log_prob_finite_difference_density():
    """p_a(a) = p_x(atanh a) |d atanh(a)/da|, the derivative taken numerically."""
    mu, log_std = torch.tensor([[0.3]], dtype=torch.float64), torch.tensor([[-0.2]], dtype=torch.float64)
    for a in (-0.9, -0.2, 0.5, 0.97):
        h = 1e-6
        dx_da = (math.atanh(a + h) - math.atanh(a - h)) / (2 * h)
        x = torch.tensor([[math.atanh(a)]], dtype=torch.float64)
        want = Normal(mu, log_std.exp()).log_prob(x).item() + math.log(dx_da)
        assert sac.squash_log_prob(x, mu, log_std).item() == pytest.approx(want, abs=1e-7)


def test_squash_log_prob_stable_in_saturation():
    x = torch.tensor([[20.0, -30.0]])
    lp = sac.squash_log_prob(x, x, torch.zeros_like(x))
    want = (-0.5 * math.log(2 * math.pi)) * 2 - 2 * (math.log(2) - 20.0) - 2 * (math.log(2) - 30.0)
    assert torch.isfinite(lp).all() and lp.item() == pytest.approx(want, rel=1e-6)


def test_actor_log_std_clamped_and_deterministic_mode():
    agent = sac.SACAgent(3, 2, SMALL)
    with torch.no_grad():
        agent.actor.net[-1].bias[2:] = 50.0
    mu, log_std = agent.actor(torch.zeros(5, 3))
    assert torch.all(log_std == SMALL.log_std_max)
    obs = np.random.default_rng(0).normal(size=(5, 3))
    a = agent.act(obs, deterministic=True)
    np.testing.assert_array_equal(a, agent.act(obs, deterministic=True))
    np.testing.assert_allclose(a, torch.tanh(agent.actor(torch.as_tensor(obs, dtype=torch.float32))[0]).detach())
    s = agent.act(obs)
    assert s.shape == (5, 2) and np.all(np.abs(s) <= 1) and not np.array_equal(s, agent.act(obs))
    with pytest.raises(ValueError, match="obs"):
        agent.act(np.zeros(3))


# --- Polyak ---
def test_polyak_arithmetic():
    online, target = torch.nn.Linear(2, 2), torch.nn.Linear(2, 2)
    torch.nn.init.constant_(online.weight, 1.0), torch.nn.init.constant_(online.bias, 1.0)
    torch.nn.init.constant_(target.weight, 0.0), torch.nn.init.constant_(target.bias, -1.0)
    sac.polyak_update(target, online, 0.1)
    torch.testing.assert_close(target.weight, torch.full((2, 2), 0.1))
    torch.testing.assert_close(target.bias, torch.full((2,), -0.8))
    sac.polyak_update(target, online, 0.1)
    torch.testing.assert_close(target.weight, torch.full((2, 2), 0.19))


def test_update_moves_targets_by_rho():
    cfg = SACConfig(hidden=(16,), batch_size=8, rho=0.25)
    agent = sac.SACAgent(3, 1, cfg)
    before = [p.clone() for p in agent.q1_target.parameters()]
    agent.update(filled(agent).sample(8))
    for b, t, p in zip(before, agent.q1_target.parameters(), agent.q1.parameters()):
        torch.testing.assert_close(t, 0.25 * p + 0.75 * b)


# --- checkpoints ---
def test_checkpoint_round_trip_exact(tmp_path):
    a = sac.SACAgent(4, 2, SMALL, seed=3)
    buf_a = filled(a, seed=3)
    for _ in range(3):
        a.update(buf_a.sample(8))
    a.save(tmp_path / "ck.pt", buf_a)
    act_a, upd_a = a.act(np.ones((3, 4))), a.update(buf_a.sample(8))

    b = sac.SACAgent(4, 2, SMALL, seed=99)
    buf_b = sac.ReplayBuffer(4, 2, 64, seed=42)
    b.load(tmp_path / "ck.pt", buf_b)
    assert b.n_updates == 3
    act_b, upd_b = b.act(np.ones((3, 4))), b.update(buf_b.sample(8))
    np.testing.assert_array_equal(act_a, act_b)
    assert upd_a == upd_b
    sa, sb = a.state_dict(), b.state_dict()
    for net in ("actor", "q1", "q2", "q1_target", "q2_target"):
        for k in sa[net]:
            assert torch.equal(sa[net][k], sb[net][k]), (net, k)
    for opt in ("actor_opt", "critic_opt", "eta_opt"):
        for i, st in sa[opt]["state"].items():
            for k, v in st.items():
                assert torch.equal(v, sb[opt]["state"][i][k]), (opt, i, k)
    assert torch.equal(sa["log_eta"], sb["log_eta"])


def test_checkpoint_rejects_other_dims(tmp_path):
    sac.SACAgent(4, 2, SMALL).save(tmp_path / "ck.pt")
    with pytest.raises(ValueError, match="obs_dim"):
        sac.SACAgent(5, 2, SMALL).load(tmp_path / "ck.pt")


def test_atomic_save_leaves_no_partial_file(tmp_path, monkeypatch):
    path = tmp_path / "ck.pt"
    agent = sac.SACAgent(3, 1, SMALL)
    agent.save(path)
    original = path.read_bytes()

    def crash(obj, f, *args, **kwargs):
        f.write(b"half a checkpoint")
        raise OSError("disk full")

    monkeypatch.setattr(torch, "save", crash)
    with pytest.raises(OSError, match="disk full"):
        agent.save(path)
    with pytest.raises(OSError):
        agent.save(tmp_path / "new.pt")
    assert path.read_bytes() == original
    assert sorted(p.name for p in tmp_path.iterdir()) == ["ck.pt"]


# --- buffer ---
def test_buffer_ring_and_sample():
    buf = sac.ReplayBuffer(2, 1, capacity=5, seed=0)
    for i in range(3):   # 3 batches of 2 rows: 6 rows into 5 slots
        rows = np.array([2 * i, 2 * i + 1], dtype=float)
        buf.add(np.stack([rows, rows], 1), rows[:, None], rows, np.stack([rows, rows], 1) + 1,
                rows == 4, rows == 5)
    assert len(buf) == 5 and buf.ptr == 1
    np.testing.assert_array_equal(buf.data["rew"], [5, 1, 2, 3, 4])   # row 0 overwritten by the 6th
    np.testing.assert_array_equal(buf.data["terminated"], [0, 0, 0, 0, 1])
    np.testing.assert_array_equal(buf.data["truncated"], [1, 0, 0, 0, 0])
    s = buf.sample(7)
    assert s["obs"].shape == (7, 2) and s["act"].shape == (7, 1) and s["rew"].shape == (7,)
    torch.testing.assert_close(s["next_obs"], s["obs"] + 1)
    torch.testing.assert_close(s["act"][:, 0], s["rew"])
    with pytest.raises(ValueError, match="act"):
        buf.add(np.zeros((2, 2)), np.zeros((2, 3)), np.zeros(2), np.zeros((2, 2)), np.zeros(2), np.zeros(2))


def test_config_validation_names_field():
    with pytest.raises(ConfigError, match="gamma"):
        SACConfig(gamma=1.0)
    with pytest.raises(ConfigError, match="eta_init"):
        SACConfig(eta_init=0.001, eta_min=0.01)
    with pytest.raises(ConfigError, match="hidden"):
        SACConfig(hidden=())
    assert SACConfig().target_entropy(3) == -1.5


@pytest.mark.skipif(not torch.cuda.is_available(), reason="no CUDA device")
def test_cuda_update_and_round_trip(tmp_path):
    a = sac.SACAgent(3, 2, SMALL, device="cuda")
    buf = filled(a)
    buf.device = torch.device("cuda")
    a.update(buf.sample(8))
    a.save(tmp_path / "ck.pt")
    b = sac.SACAgent(3, 2, SMALL, device="cuda", seed=5)
    b.load(tmp_path / "ck.pt")
    np.testing.assert_array_equal(a.act(np.ones((2, 3))), b.act(np.ones((2, 3))))


def test_critic_warmup_keeps_the_actor_and_temperature_still():
    agent = sac.SACAgent(4, 2, SACConfig(hidden=(16, 16), batch_size=8, critic_warmup=3), seed=0)
    buf = sac.ReplayBuffer(4, 2, 64, seed=0)
    rng = np.random.default_rng(0)
    buf.add(rng.normal(size=(32, 4)), rng.uniform(-1, 1, (32, 2)), rng.normal(size=32), rng.normal(size=(32, 4)),
            np.zeros(32), np.zeros(32))
    actor0 = [p.detach().clone() for p in agent.actor.parameters()]
    q0 = [p.detach().clone() for p in agent.q1.parameters()]
    eta0 = agent.eta
    for _ in range(3):
        agent.update(buf.sample(8))
    assert all(torch.equal(a, b) for a, b in zip(actor0, agent.actor.parameters()))
    assert agent.eta == eta0
    assert not all(torch.equal(a, b) for a, b in zip(q0, agent.q1.parameters()))
    agent.update(buf.sample(8))                          # the 4th update moves the actor
    assert not all(torch.equal(a, b) for a, b in zip(actor0, agent.actor.parameters()))


def test_policy_samples_reproducibly_or_takes_the_mean():
    from gsl_mujoco.agents.policies import actor_policy, make_policy

    agent = sac.SACAgent(15, 3, SACConfig(hidden=(32, 32)), seed=3)
    obs = np.random.default_rng(0).uniform(0, 1, (64, 15)).astype(np.float32)
    a1, a2 = actor_policy(agent.actor, "sample", seed=5)(obs), actor_policy(agent.actor, "sample", seed=5)(obs)
    mean = actor_policy(agent.actor, "mean")(obs)
    assert np.array_equal(a1, a2)                                   # same seed, same actions
    assert not np.allclose(a1, mean) and np.all(np.abs(a1) < 1.0)   # sampled, squashed
    assert np.allclose(mean, agent.act(obs, deterministic=True))
    with pytest.raises(ConfigError, match="action = 'best' is not one of"):
        make_policy("sac", "stage1", action="best")


def test_focus_rows_fill_their_share_of_the_minibatch_and_survive_a_checkpoint():
    buf = sac.ReplayBuffer(1, 1, capacity=100, seed=3)
    rows = np.arange(100, dtype=float)
    focus = rows % 10 == 0                              # 10 of 100 rows
    buf.add(rows[:, None], rows[:, None], rows, rows[:, None], 0 * rows, 0 * rows, focus=focus)
    drawn = buf.sample(400, focus_fraction=0.5)["rew"].numpy()
    assert np.all(drawn[:200] % 10 == 0)               # round(0.5 * 400) rows from the focus rows
    share = np.mean(drawn % 10 == 0)
    assert 0.5 + 0.5 * 0.1 - 0.06 < share < 0.5 + 0.5 * 0.1 + 0.06   # the rest uniform: 55% in all
    # focus_fraction 0 is the uniform draw of before, from the same random stream
    a, b = sac.ReplayBuffer(1, 1, 100, seed=5), sac.ReplayBuffer(1, 1, 100, seed=5)
    for x in (a, b):
        x.add(rows[:, None], rows[:, None], rows, rows[:, None], 0 * rows, 0 * rows, focus=focus)
    expected = np.random.default_rng(5).integers(0, 100, size=64)
    np.testing.assert_array_equal(a.sample(64, 0.0)["rew"].numpy(), expected)
    np.testing.assert_array_equal(b.sample(64)["rew"].numpy(), expected)
    # the focus flags are part of the checkpoint
    restored = sac.ReplayBuffer(1, 1, capacity=100)
    restored.load_state_dict(buf.state_dict())
    np.testing.assert_array_equal(restored.focus, focus)
    # rows added after a draw are drawn too (the focus rows are looked up again after each change)
    grow = sac.ReplayBuffer(1, 1, capacity=10, seed=1)
    one = np.ones(1)
    grow.add(one[:, None], one[:, None], one, one[:, None], 0 * one, 0 * one, focus=[True])
    assert set(grow.sample(50, 1.0)["rew"].numpy()) == {1.0}
    grow.add(2 * one[:, None], one[:, None], 2 * one, one[:, None], 0 * one, 0 * one, focus=[True])
    assert set(grow.sample(50, 1.0)["rew"].numpy()) == {1.0, 2.0}
    with pytest.raises(ValueError, match="focus_fraction"):
        buf.sample(8, focus_fraction=1.5)
    with pytest.raises(ValueError, match="focus has shape"):
        buf.add(rows[:2, None], rows[:2, None], rows[:2], rows[:2, None], rows[:2], rows[:2], focus=[True])


def test_anchor_pulls_the_mean_action_to_the_reference_only_where_weighted():
    cfg = SACConfig(hidden=(16, 16), batch_size=32, buffer_size=64, learning_starts=0, anchor_weight=50.0)
    batch = filled(sac.SACAgent(3, 2, cfg)).sample(32)
    ref = torch.full((32, 2), 0.5)
    gap = lambda agent: float(((agent.actor.deterministic(batch["obs"]).detach() - ref) ** 2).sum(-1).mean())
    plain, zero_weight, anchored = (sac.SACAgent(3, 2, cfg, seed=4) for _ in range(3))
    start = gap(anchored)
    for _ in range(200):
        plain.update(dict(batch))
        zero_weight.update(dict(batch, ref_act=ref, ref_weight=torch.zeros(32)))
        out = anchored.update(dict(batch, ref_act=ref, ref_weight=torch.ones(32)))
    assert out["anchor_loss"] > 0.0
    assert gap(anchored) < 0.2 * start and gap(anchored) < 0.2 * gap(plain)   # the term dominates
    # weight 0 everywhere leaves plain SAC, update for update
    for a, b in zip(plain.actor.parameters(), zero_weight.actor.parameters()):
        assert torch.equal(a, b)
