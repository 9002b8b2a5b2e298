"""A full baseline mission (Phase 0 search, then MLE + EMGR through the RCBF) finds the source."""
import numpy as np
import pytest

from gsl_mujoco.agents.evaluate import summarize
from gsl_mujoco.mission import Mission


def without_wall_time(records: list) -> list:
    return [{k: v for k, v in r.items() if k != "wall_time_s"} for r in records]


def test_emgr_baseline_flies_an_easy_stage1_episode_to_success():
    # seed 2: the source lies ~70 m from the spawn; measured: success after 402 steps, 258 tracking
    m = Mission("stage1", nplume=1, method="emgr", seeds=[2], autoreset=False)
    m.reset()
    phases, clearance = [], []
    while not m.all_done:
        _, _, term, trunc, info = m.step(np.zeros((1, 3)))
        phases.append(int(info["phase"][0]))
        clearance.append(float(info["clearance"][0]))
    assert m.outcome[0] == "success" and m.distance_to_source()[0] < 5.0
    assert phases[0] == 0 and phases[-1] == 1            # searched first, then tracked
    assert min(clearance) > 0.0                           # never inside an obstacle
    assert len(phases) < 1000


def test_summary_of_records_matches_hand_counts():
    recs = [{"outcome": o, "final_distance": d, "steps": s, "total_steps": s + 10, "detected": s > 0,
             "rcbf_active_steps": a, "max_correction": c, "min_barrier": h, "violations": 0}
            for o, d, s, a, c, h in [("success", 4.0, 100, 10, 1.0, 3.0), ("timeout", 40.0, 2000, 0, 0.0, 9.0),
                                     ("success", 4.5, 300, 30, 2.5, 2.6), ("collision", 20.0, 50, 50, 7.0, -0.1)]]
    s = summarize(recs)
    assert s["success_rate"] == 0.5 and s["collision_rate"] == 0.25 and s["episodes"] == 4
    assert s["median_final_distance"] == np.median([4.0, 40.0, 4.5, 20.0])
    assert s["median_steps"] == 200.0
    assert s["rcbf_active_fraction"] == 90 / 2450
    assert s["max_correction"] == 7.0 and s["min_barrier"] == -0.1


def test_shared_plume_evaluation_gives_one_record_per_drone():
    import pytest

    from gsl_mujoco.agents.evaluate import run_episodes
    from gsl_mujoco.config import ConfigError, stage_config

    short = stage_config("stage1", search_steps=15, tracking_steps=15)
    recs = run_episodes("random", short, episodes=4, batch=4, drones_per_plume=2, progress=False)
    assert [r["episode"] for r in recs] == [0, 1, 2, 3]
    assert all(r["total_steps"] <= 30 and r["outcome"] in ("success", "timeout", "collision") for r in recs)
    with pytest.raises(ConfigError, match="episodes = 3 must be a multiple of drones_per_plume = 2"):
        run_episodes("random", short, episodes=3, batch=4, drones_per_plume=2, progress=False)


def test_worker_processes_fly_the_same_episodes():
    from gsl_mujoco.agents.evaluate import run_episodes
    from gsl_mujoco.config import stage_config

    short = stage_config("stage1", search_steps=12, tracking_steps=12)
    kw = dict(episodes=4, batch=2, seed=3, progress=False)
    one = run_episodes("random", short, workers=1, **kw)
    two = run_episodes("random", short, workers=2, **kw)
    assert without_wall_time(one) == without_wall_time(two) and [r["episode"] for r in two] == [0, 1, 2, 3]


def test_episode_ids_replay_the_records_of_those_episodes():
    """Flying episodes 3 and 0 alone gives the records they had in the full evaluation (the same
    scenes, spawns and noise streams; the baseline is deterministic given them)."""
    from gsl_mujoco.agents.evaluate import run_episodes
    from gsl_mujoco.config import ConfigError, stage_config

    short = stage_config("stage1", search_steps=12, tracking_steps=12, plume_warmup_steps=20)
    kw = dict(episodes=4, batch=2, seed=3, progress=False)
    full = without_wall_time(run_episodes("emgr", short, **kw))
    replay = without_wall_time(run_episodes("emgr", short, episode_ids=[3, 0], **kw))
    assert replay == [full[3], full[0]]
    assert len({r["final_distance"] for r in full}) == 4                 # four different episodes
    with pytest.raises(ConfigError, match="episode_ids"):
        run_episodes("emgr", short, episode_ids=[4], **kw)
    with pytest.raises(ConfigError, match="drones_per_plume = 1"):
        run_episodes("emgr", short, episode_ids=[0], drones_per_plume=2, **kw)


def test_hint_method_blends_back_to_the_planner_command():
    # Eq. (blend) with v_RL = v_max * planner_command(s) = v_emgr: u_blend = v_emgr whatever omega_act
    from gsl_mujoco.agents.policies import ONBOARD_METHOD, make_policy

    m = Mission("stage1", nplume=1, method=ONBOARD_METHOD["hint"], seeds=[2], autoreset=False)
    policy = make_policy("hint")
    obs = m.reset()
    gaps, weights = [], []
    for _ in range(600):
        action = policy(obs)
        onboard = m.onboard
        if onboard.phase[0] == 1:
            _, info = onboard.act(action, m.vehicle.position, m.obstacles, m.counts)
            gaps.append(np.abs(info["u_blend"] - onboard.v_emgr).max())
            weights.append(info["w_act"][0])
        obs, _, term, trunc, _ = m.step(action)
        if term[0] or trunc[0]:
            break
    assert len(gaps) > 50 and max(weights) > 0.1          # tracked, with the policy holding authority
    assert max(gaps) < 1e-4 * m.task.v_max                 # float32 state rounding only


def test_provenance_names_the_constants_and_the_policy_bytes():
    import hashlib
    import json

    from gsl_mujoco.agents.evaluate import provenance
    from gsl_mujoco.agents.policies import shipped_policy_path
    from gsl_mujoco.config import SupervisorConfig

    base = json.loads(json.dumps(provenance("emgr-pf-kl", "stage2")))         # JSON round trip
    assert base["autonomy_config"]["supervisor"]["d_sigma"] == SupervisorConfig().d_sigma
    assert "policy_sha256" not in base
    sac = provenance("sac", "stage1")
    path = shipped_policy_path("stage1")
    assert sac["policy_file"] == str(path)
    assert sac["policy_sha256"] == hashlib.sha256(path.read_bytes()).hexdigest()
    tuned = provenance("emgr-pf-kl", "stage1", overrides={"supervisor.d_sigma": "30"})
    assert tuned["autonomy_config"]["supervisor"]["d_sigma"] == 30.0
    assert tuned["overrides"] == {"supervisor.d_sigma": "30"} and base["overrides"] == {}


def test_a_policy_flies_with_its_own_constants_unless_set_says_otherwise(tmp_path, monkeypatch):
    import torch

    import gsl_mujoco.agents.evaluate as evaluate
    from gsl_mujoco.agents.policies import policy_constants, shipped_policy_path

    blob = torch.load(shipped_policy_path("stage2"), weights_only=True)
    assert policy_constants(shipped_policy_path("stage2")) == {}          # shipped Stage 2: the defaults
    gate = {"supervisor.pf_fusion": "mle_valid", "supervisor.d_sigma": "30"}
    assert policy_constants(shipped_policy_path("stage1")) == gate        # shipped Stage 1: the fusion gate
    carried = {"supervisor.pf_fusion": "mle_valid", "supervisor.d_sigma": 30.0}
    torch.save({**blob, "autonomy_overrides": carried}, tmp_path / "gated.pt")
    gated = tmp_path / "gated.pt"

    flown = []

    class Stop(Exception):
        pass

    def mission(*args, **kwargs):          # records what the evaluation would fly, then stops it
        flown.append(kwargs["autonomy_overrides"])
        raise Stop

    monkeypatch.setattr(evaluate, "Mission", mission)
    for overrides, expected in ((None, carried), ({"supervisor.d_sigma": "5"}, {**carried, "supervisor.d_sigma": "5"})):
        with pytest.raises(Stop):
            evaluate.run_episodes("sac", "stage1", 1, batch=1, policy_file=gated, progress=False,
                                  mission_kwargs={"autonomy_overrides": overrides})
        assert flown[-1] == expected
    with pytest.raises(Stop):                 # the baselines ignore policy files
        evaluate.run_episodes("emgr", "stage1", 1, batch=1, policy_file=gated, progress=False)
    assert flown[-1] == {}
    record = evaluate.provenance("sac", "stage1", gated, {"supervisor.d_sigma": "5"})
    assert record["policy_constants"] == carried
    assert record["autonomy_config"]["supervisor"]["pf_fusion"] == "mle_valid"
    assert record["autonomy_config"]["supervisor"]["d_sigma"] == 5.0


def test_overrides_reach_the_flying_stack_on_top_of_the_stage():
    from gsl_mujoco.mission import Mission

    m = Mission("stage2", method="emgr-pf-kl", autonomy_overrides={"supervisor.pf_fusion": "mle_valid",
                                                                   "pf.particles": "500", "forward.backend": "warp"})
    assert m.onboard.cfg.supervisor.pf_fusion == "mle_valid" and m.onboard.pf.particles.shape[1] == 500
    for block in (m.onboard.mle, m.onboard.pf):         # the estimators' model runs on the plume's device
        assert block.forward.cfg.backend == "warp" and block.forward.device == m.plume.device
    assert m.onboard.cfg.flight_band == tuple(m.task.flight_band) and m.onboard.cfg.v_max == m.task.v_max
