"""The kinematic vehicle is exactly Eq. (dynamics); VehicleConfig validation; make_vehicle API."""
import mujoco
import numpy as np
import pytest

from gsl_mujoco.config import ConfigError, VehicleConfig
from gsl_mujoco.models import MODELS_DIR
from gsl_mujoco.vehicle import KinematicVehicle, make_vehicle
from gsl_mujoco.vehicle.kinematic import project

SCENE = (f'<mujoco><include file="{MODELS_DIR}/quadrotor.xml"/>'
         '<worldbody><geom type="plane" size="300 300 0.1"/></worldbody></mujoco>')


def kin(nworld=1, **kw):
    return make_vehicle(VehicleConfig(**kw), nworld)


@pytest.mark.parametrize("field,value", [
    ("kind", "boat"), ("backend", "bullet"), ("device", "tpu"), ("v_max", 0.0), ("dt", -0.1),
    ("z_min", -1.0), ("z_max", 3.0), ("z_max", 200.0), ("d_max", -0.01), ("disturbance", "gauss"),
    ("physics_dt", 0.003), ("physics_dt", 0.2), ("drag_linear", -1.0), ("max_tilt_deg", 90.0),
    ("att_kp", 0.0), ("domain", (1.0, 2.0))])
def test_config_rejects_bad_values_naming_the_field(field, value):
    with pytest.raises(ConfigError, match=field):
        VehicleConfig(**{field: value})


def test_config_defaults_follow_the_paper():
    c = VehicleConfig()
    assert (c.v_max, c.dt, c.z_min, c.z_max, c.d_max) == (8.0, 0.1, 4.0, 60.0, 0.05)
    assert c.domain == (256.0, 128.0, 128.0) and c.substeps == 20
    assert c.lower == (0.0, 0.0, 4.0) and c.upper == (256.0, 128.0, 60.0)


def test_hand_computed_steps_without_disturbance():
    v = kin(disturbance="none")
    v.reset([[10.0, 20.0, 30.0]])
    r1 = v.step([[1.0, 2.0, -3.0]], wind=[[5.0, 5.0, 5.0]])
    np.testing.assert_array_equal(r1, [[10.0 + 0.1, 20.0 + 0.2, 30.0 - 0.3]])
    r2 = v.step([[-4.0, 0.0, 0.5]], wind=np.zeros((1, 3)), dt=0.25)
    np.testing.assert_array_equal(r2, [[10.1 - 1.0, 20.2, 29.7 + 0.125]])
    np.testing.assert_allclose(v.velocity, [[-4.0, 0.0, 0.5]], atol=1e-12)
    np.testing.assert_array_equal(v.attitude, [[1.0, 0.0, 0.0, 0.0]])


def test_projection_at_domain_and_band_edges():
    v = kin(nworld=3, disturbance="none")
    v.reset([[1.0, 127.9, 5.0], [255.0, 0.5, 59.0], [100.0, 60.0, 30.0]])
    r = v.step([[-20.0, 5.0, -30.0], [20.0, -10.0, 30.0], [0.0, 0.0, 0.0]])
    np.testing.assert_array_equal(r, [[0.0, 128.0, 4.0], [256.0, 0.0, 60.0], [100.0, 60.0, 30.0]])
    # realised velocity is the projected displacement over dt
    np.testing.assert_allclose(v.velocity[0], [-10.0, 1.0, -10.0], atol=1e-9)
    # reset projects too, and project() is the same Pi_Omega
    v.reset([[-5.0, 200.0, 1.0], [300.0, -1.0, 99.0], [1.0, 1.0, 10.0]])
    np.testing.assert_array_equal(v.position, [[0.0, 128.0, 4.0], [256.0, 0.0, 60.0], [1.0, 1.0, 10.0]])
    np.testing.assert_array_equal(project(np.array([[-1.0, 64.0, 80.0]]), VehicleConfig()), [[0.0, 64.0, 60.0]])


@pytest.mark.parametrize("mode", ["ball", "sphere"])
def test_step_is_eq_dynamics_with_the_drawn_disturbance(mode):
    cfg = VehicleConfig(disturbance=mode)
    v = make_vehicle(cfg, 4)
    v.reset(np.tile([100.0, 60.0, 30.0], (4, 1)), seeds=[1, 2, 3, 4])
    rng = np.random.default_rng(0)
    radii, ds = [], []
    for _ in range(300):
        r0, u = v.position, rng.uniform(-8, 8, (4, 3))
        r1 = v.step(u, np.zeros((4, 3)))
        d = v.last_disturbance
        np.testing.assert_array_equal(r1, np.clip(r0 + cfg.dt * (u + d), cfg.lower, cfg.upper))
        radii.append(np.linalg.norm(d, axis=1))
        ds.append(d)
    radii = np.concatenate(radii)
    assert np.all(np.abs(np.concatenate(ds).mean(axis=0)) < 0.1 * cfg.d_max)   # no preferred direction
    assert radii.max() <= cfg.d_max * (1 + 1e-12)
    if mode == "sphere":
        np.testing.assert_allclose(radii, cfg.d_max, rtol=1e-12)
    else:   # uniform in the ball: (|d|/d_max)^3 is uniform on [0, 1], mean 1/2 (std of mean 0.008)
        assert abs(np.mean((radii / cfg.d_max) ** 3) - 0.5) < 0.04
        assert radii.min() < 0.5 * cfg.d_max


def test_seeds_reproduce_and_worlds_are_independent():
    u = np.array([[1.0, 0.0, 0.0], [0.0, 2.0, 0.0]])
    a, b = kin(nworld=2), kin(nworld=2)
    a.reset(np.tile([50.0, 50.0, 20.0], (2, 1)), seeds=[7, 8])
    b.reset(np.tile([50.0, 50.0, 20.0], (2, 1)), seeds=[7, 9])
    c = kin(nworld=1)
    c.reset([[50.0, 50.0, 20.0]], seeds=[7])
    for _ in range(20):
        ra, rb, rc = a.step(u, np.zeros((2, 3))), b.step(u * [[1], [-3]], np.zeros((2, 3))), c.step(u[:1], None)
        np.testing.assert_array_equal(ra[0], rb[0])      # world 0 ignores world 1's seed and command
        np.testing.assert_array_equal(ra[0], rc[0])      # and equals a one-world run with its seed
    assert not np.allclose(a.last_disturbance[0], a.last_disturbance[1])


def test_bad_inputs_name_the_argument():
    v = kin(nworld=2)
    with pytest.raises(ValueError, match="positions"):
        v.reset(np.zeros((3, 3)))
    with pytest.raises(ValueError, match="u_cmd"):
        v.step(np.zeros((2, 2)), np.zeros((2, 3)))
    with pytest.raises(ValueError, match="u_cmd"):
        v.step([[np.nan, 0, 0], [0, 0, 0]], np.zeros((2, 3)))
    with pytest.raises(ValueError, match="seeds"):
        v.reset(np.zeros((2, 3)), seeds=[1])
    with pytest.raises(ValueError, match="dt"):
        v.step(np.zeros((2, 3)), None, dt=0.0)
    with pytest.raises(ConfigError, match="nworld"):
        make_vehicle(VehicleConfig(), 0)
    with pytest.raises(ConfigError, match="model"):
        make_vehicle(VehicleConfig(kind="quadrotor"), 1)
    with pytest.raises(ValueError, match="model"):
        v.host_data(0)


def test_pose_is_mirrored_into_the_scene():
    model = mujoco.MjModel.from_xml_string(SCENE)
    v = make_vehicle(VehicleConfig(disturbance="none"), 2, model)
    assert isinstance(v, KinematicVehicle) and len(v.datas) == 2
    v.reset([[10.0, 20.0, 30.0], [40.0, 50.0, 5.0]])
    v.step([[1.0, 0.0, 0.0], [0.0, 0.0, -5.0]], None)
    body = model.body("drone").id
    for w in range(2):
        np.testing.assert_allclose(v.host_data(w).xpos[body], v.position[w], atol=1e-12)
    fresh = [mujoco.MjData(model)]
    v.sync(fresh)
    np.testing.assert_allclose(fresh[0].xpos[body], [10.1, 20.0, 30.0], atol=1e-12)
    np.testing.assert_allclose(fresh[0].qvel[:3], [1.0, 0.0, 0.0], atol=1e-9)


def test_reset_of_some_worlds_leaves_the_others_and_restarts_their_streams():
    u = np.array([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
    start = np.array([[50.0, 50.0, 20.0], [60.0, 60.0, 30.0]])
    v, fresh = kin(nworld=2), kin(nworld=2)
    v.reset(start, seeds=[3, 4])
    for _ in range(300):                        # past one block of raw draws
        v.step(u, None)
    moved = v.position
    v.reset(start, seeds=[3, 5], worlds=[1])
    np.testing.assert_array_equal(v.position[0], moved[0])
    np.testing.assert_array_equal(v.position[1], start[1])
    fresh.reset(start, seeds=[9, 5])
    for _ in range(5):
        v.step(u, None)
        fresh.step(u, None)
        np.testing.assert_array_equal(v.last_disturbance[1], fresh.last_disturbance[1])
    with pytest.raises(ValueError, match="worlds"):
        v.reset(start, worlds=[2])
