"""Scene and episode sampling: every spawn/obstacle/source rule over many seeded episodes, and the
MuJoCo scene's slots, markers and cameras."""
import mujoco
import numpy as np
import pytest

from gsl_mujoco import scene
from gsl_mujoco.config import STAGES, ConfigError, PlumeConfig, TaskConfig, stage_config

PLUME = PlumeConfig()
N_EPISODES = 200


def _episodes(stage, n=N_EPISODES, seed=0):
    rng = np.random.default_rng(seed)
    return [scene.sample_episode(rng, STAGES[stage], PLUME) for _ in range(n)]


@pytest.mark.parametrize("stage", sorted(STAGES))
def test_every_rule_holds_over_many_episodes(stage):
    cfg = STAGES[stage]
    lx, ly, lz = PLUME.domain
    rx, ry = cfg.source_region
    for ep in _episodes(stage):
        src, obs, spawn = ep["source"], ep["obstacles"], ep["spawn"]
        assert src.shape == (3,) and spawn.shape == (3,) and obs.shape[1] == 4
        # source: the stage's centred region, z in [0, 12] m
        assert abs(src[0] - lx / 2) <= rx / 2 and abs(src[1] - ly / 2) <= ry / 2
        assert 0.0 <= src[2] <= 12.0
        # obstacles: 3..5 spheres of radius 5..12 m, inside the domain, not covering the source
        assert 3 <= len(obs) <= 5
        r = obs[:, 3]
        assert np.all((r >= 5.0) & (r <= 12.0))
        assert np.all((obs[:, 0] >= r) & (obs[:, 0] <= lx - r) & (obs[:, 1] >= r) & (obs[:, 1] <= ly - r))
        assert np.all((obs[:, 2] >= 0.0) & (obs[:, 2] + r <= lz))
        assert np.all(np.linalg.norm(obs[:, :3] - src, axis=1) > r + cfg.source_clearance)
        # spawn: > 30 m horizontally from the source, > 5 m from every surface, in the flight band
        assert np.hypot(*(spawn[:2] - src[:2])) > 30.0
        assert np.all(np.linalg.norm(obs[:, :3] - spawn, axis=1) - r > 5.0)
        assert 4.0 <= spawn[2] <= 60.0
        assert 0.0 <= spawn[0] <= lx and 0.0 <= spawn[1] <= ly


@pytest.mark.parametrize("stage", sorted(STAGES))
def test_spawns_and_sources_vary(stage):
    """The authors' simulator always spawned at one point in Stage 2/3; here spawns spread out."""
    eps = _episodes(stage)
    spawns = np.array([e["spawn"] for e in eps])
    sources = np.array([e["source"] for e in eps])
    assert len(np.unique(spawns.round(3), axis=0)) == len(eps)
    # Uniform over ~252 x 124 m has std ~73 m / ~36 m; a single point would have 0.
    assert spawns[:, 0].std() > 40.0 and spawns[:, 1].std() > 20.0 and spawns[:, 2].std() > 8.0
    rx, ry = STAGES[stage].source_region
    assert sources[:, 0].std() > 0.2 * rx and sources[:, 1].std() > 0.2 * ry
    counts = {len(e["obstacles"]) for e in eps}
    assert counts == {3, 4, 5}


def test_stage1_source_region_is_central_and_smaller():
    s1 = np.array([e["source"] for e in _episodes("stage1", 100)])
    s2 = np.array([e["source"] for e in _episodes("stage2", 100)])
    assert np.ptp(s1[:, 0]) <= 80.0 and np.ptp(s1[:, 1]) <= 40.0
    assert np.ptp(s2[:, 0]) > 120.0 and np.ptp(s2[:, 1]) > 55.0


def test_sampling_is_seeded():
    a, b, c = _episodes("stage2", 5, 1), _episodes("stage2", 5, 1), _episodes("stage2", 5, 2)
    for x, y in zip(a, b):
        for k in x:
            np.testing.assert_array_equal(x[k], y[k])
    assert not np.allclose(a[0]["spawn"], c[0]["spawn"])


def test_infeasible_rules_fail_with_a_clear_error():
    cfg = stage_config("stage1", spawn_source_distance=1000.0, max_tries=50)
    with pytest.raises(RuntimeError, match="drone spawn.*50 tries.*horizontally from the source"):
        scene.sample_episode(np.random.default_rng(0), cfg, PLUME)
    with pytest.raises(ConfigError, match="obstacle_count\\[1\\]"):
        scene.sample_episode(np.random.default_rng(0), stage_config("stage1", obstacle_count=(3, 9)), PLUME)


@pytest.mark.parametrize("changes, field", [
    ({"vehicle": "plane"}, "vehicle"), ({"obstacle_count": (5, 3)}, "obstacle_count\\[1\\]"),
    ({"obstacle_radius": (0.0, 3.0)}, "obstacle_radius\\[0\\]"), ({"d_conv": 0.0}, "d_conv"),
    ({"spawn_height": (2.0, 10.0)}, "spawn_height\\[0\\]"), ({"stability_class": "Z"}, "stability_class"),
    ({"search_steps": 1.5}, "search_steps")])
def test_task_config_validation_names_the_field(changes, field):
    with pytest.raises(ConfigError, match=field):
        TaskConfig(**changes)


def test_stage_presets():
    for name, cfg in STAGES.items():
        assert cfg.name == name and cfg.search_steps == 1000 and cfg.tracking_steps == 2000
        assert cfg.time_limit == pytest.approx(300.0) and cfg.d_conv == 5.0 and cfg.v_max == 8.0
    assert STAGES["stage1"].source_region == (80.0, 40.0)
    assert STAGES["stage2"].source_region == STAGES["stage3"].source_region == (226.0, 98.0)
    p3 = STAGES["stage3"].plume_config()
    assert p3.source_drift and p3.drift_theta == 0.03 and p3.drift_sigma == 0.4
    assert not STAGES["stage2"].plume_config().source_drift
    with pytest.raises(ConfigError, match="stage4"):
        stage_config("stage4")


def test_model_slots_markers_and_cameras():
    cfg = PlumeConfig(max_obstacles=10)
    model = scene.build_model(cfg)
    ids = scene.obstacle_geom_ids(model)
    assert len(ids) == 10
    cams = {model.camera(i).name: i for i in range(model.ncam)}
    assert {"chase", "top"} <= set(cams)
    assert model.cam_mode[cams["chase"]] == mujoco.mjtCamLight.mjCAMLIGHT_TRACKCOM
    assert model.cam_bodyid[cams["chase"]] == model.body("drone").id
    # Everything but the drone is visual only: collisions are analytic.
    drone = model.body("drone").id
    others = [g for g in range(model.ngeom) if model.geom_bodyid[g] != drone]
    assert np.all(model.geom_contype[others] == 0) and np.all(model.geom_conaffinity[others] == 0)

    obs = np.array([[50.0, 60.0, 10.0, 7.0], [200.0, 30.0, 5.0, 11.0]])
    scene.place_obstacles(model, obs)
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    np.testing.assert_allclose(data.geom_xpos[ids[:2]], obs[:, :3])
    np.testing.assert_allclose(model.geom_size[ids[:2], 0], obs[:, 3])
    assert np.all(model.geom_rgba[ids[:2], 3] == 1.0)
    assert np.all(model.geom_rgba[ids[2:], 3] == 0.0) and np.all(data.geom_xpos[ids[2:], 2] < 0)
    with pytest.raises(ConfigError, match="11 rows.*10 obstacle slots"):
        scene.place_obstacles(model, np.ones((11, 4)))

    est = model.geom("estimate").id
    assert model.geom_rgba[est, 3] == 0.0   # hidden until the autonomy sets one
    scene.place_marker(model, "estimate", (10.0, 20.0, 3.0))
    mujoco.mj_forward(model, data)
    np.testing.assert_allclose(data.geom_xpos[est], (10.0, 20.0, 3.0))
    assert model.geom_rgba[est, 3] == 1.0
    with pytest.raises(ValueError, match="markers"):
        scene.place_marker(model, "nothing", None)


def test_floor_and_top_camera_fit_the_domain():
    cfg = PlumeConfig(domain=(400.0, 100.0, 128.0))
    model = scene.build_model(cfg)
    floor = model.geom("floor").id
    np.testing.assert_allclose(model.geom_size[floor, :2], (200.0, 50.0))
    np.testing.assert_allclose(model.geom_pos[floor, :2], (200.0, 50.0))
    top = model.camera("top")
    # The 4:3 view at the camera's height spans the whole length.
    half_w = top.pos[2] * np.tan(np.radians(model.cam_fovy[top.id]) / 2) * 4 / 3
    assert half_w >= 200.0 and np.allclose(top.pos[:2], (200.0, 50.0))
