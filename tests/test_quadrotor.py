"""The MJCF quadrotor and its cascaded velocity controller (mujoco backend)."""
import mujoco
import numpy as np
import pytest

from gsl_mujoco.config import ConfigError, VehicleConfig
from gsl_mujoco.models import MODELS_DIR, path
from gsl_mujoco.vehicle import DroneModel, QuadrotorVehicle, drag_force, make_vehicle

SCENE = (f'<mujoco><include file="{MODELS_DIR}/quadrotor.xml"/>'
         '<worldbody><geom type="plane" size="300 300 0.1"/></worldbody></mujoco>')
P0 = np.array([[100.0, 60.0, 30.0]])
ZERO = np.zeros((1, 3))


def quad(nworld=1, **kw) -> QuadrotorVehicle:
    v = make_vehicle(VehicleConfig(kind="quadrotor", **kw), nworld, mujoco.MjModel.from_xml_string(SCENE))
    v.reset(np.tile(P0, (nworld, 1)))
    return v


def tilt_deg(q):
    """Angle between body z and world z for (W, 4) quaternions."""
    return np.degrees(np.arccos(np.clip(1 - 2 * (q[:, 1] ** 2 + q[:, 2] ** 2), -1, 1)))


def test_model_is_a_realistic_450_class_quadrotor():
    model = mujoco.MjModel.from_xml_path(str(path("quadrotor.xml")))
    dr = DroneModel.from_model(model)
    assert dr.mass == pytest.approx(1.5)
    assert 2.0 <= dr.thrust_max.sum() / (dr.mass * dr.gravity) <= 2.5
    assert 0.01 < dr.inertia[0, 0] < 0.03 and dr.inertia[2, 2] > dr.inertia[0, 0]
    np.testing.assert_allclose(dr.hover_thrusts, dr.mass * dr.gravity / 4)
    assert [model.actuator(f"thrust{i}").gear[5] for i in range(4)] == [0.016, -0.016, 0.016, -0.016]
    for name in ("rotor0", "rotor1", "rotor2", "rotor3", "imu"):
        assert model.site(name).bodyid == model.body("drone").id
    with pytest.raises(ConfigError, match="drone"):
        DroneModel.from_model(mujoco.MjModel.from_xml_string("<mujoco><worldbody/></mujoco>"))


def test_mixer_produces_the_requested_wrench_in_mujoco():
    model = mujoco.MjModel.from_xml_string(SCENE)
    dr, d = DroneModel.from_model(model), mujoco.MjData(model)
    d.qpos[dr.qpos:dr.qpos + 7] = (0, 0, 10, 1, 0, 0, 0)
    wrench = np.array([16.0, 0.3, -0.2, 0.05])           # T [N], tau_x, tau_y, tau_z [N m]
    d.act[dr.act] = dr.mixer @ wrench                    # the motors' current thrusts
    mujoco.mj_forward(model, d)
    qf = d.qfrc_actuator[dr.dof:dr.dof + 6]
    np.testing.assert_allclose(qf[:3], [0, 0, wrench[0]], atol=1e-9)
    np.testing.assert_allclose(qf[3:], wrench[1:], atol=1e-9)


def test_hover_holds_the_spot_and_recovers_from_a_tilt():
    v = quad()
    for _ in range(100):                                  # 10 s at rest
        v.step(ZERO, ZERO)
    assert np.linalg.norm(v.position - P0) < 1e-3
    # knock it: 15 deg roll and a 0.3 m/s sideways velocity, then zero command for 10 s
    d, a = v.datas[0], v.drone.qpos
    d.qpos[a + 3:a + 7] = (np.cos(np.radians(7.5)), np.sin(np.radians(7.5)), 0.0, 0.0)
    d.qvel[v.drone.dof:v.drone.dof + 3] = (0.0, 0.3, 0.0)
    for _ in range(100):
        v.step(ZERO, ZERO)
    assert tilt_deg(v.attitude)[0] < 0.1
    assert np.linalg.norm(v.velocity) < 0.01
    assert np.linalg.norm(v.position - P0) < 0.10      # the knock moves it a few cm, then it holds


@pytest.mark.parametrize("axis,target,t90_bound", [(0, 5.0, 1.3), (2, 2.0, 0.8), (1, -5.0, 1.3)])
def test_velocity_step_response(axis, target, t90_bound):
    """Measured (docs/vehicle.md): t90 = 0.94 s for 5 m/s in x, 0.51 s for 2 m/s in z."""
    v = quad()
    cmd = np.zeros((1, 3))
    cmd[0, axis] = target
    h = v.cfg.physics_dt
    vs = np.array([v.step(cmd, ZERO, dt=h) is not None and v.velocity[0] for _ in range(int(5.0 / h))])
    along = vs[:, axis] / target
    t90 = h * (np.argmax(along >= 0.9) + 1)
    assert t90 <= t90_bound
    assert along.max() < 1.05                              # overshoot below 5 %
    assert abs(along[-1] - 1.0) < 0.01                     # within 1 % after 5 s
    others = np.delete(vs[-1], axis)
    assert np.all(np.abs(others) < 0.05)
    # at constant speed the thrust m g e_z - F_drag tilts just enough to balance the drag
    thrust = np.array([0.0, 0.0, 1.5 * 9.81]) - drag_force(v.cfg, v.velocity, ZERO)[0]
    expected = np.degrees(np.arctan2(np.linalg.norm(thrust[:2]), thrust[2]))
    assert tilt_deg(v.attitude)[0] == pytest.approx(expected, abs=0.3)


def test_command_is_clipped_to_v_max():
    v = quad()
    for _ in range(60):
        v.step([[30.0, 0.0, 0.0]], ZERO)
    assert v.velocity[0, 0] == pytest.approx(8.0, abs=0.05)


def _steady_drift(cfg, wind):
    """Root of -m K_p v + F_drag(v - w) - F_drag(v) = 0 along x: the P-only steady state (bisection)."""
    m = 1.5

    def f(v):
        vel = np.array([[v, 0.0, 0.0]])
        return (-m * cfg.vel_kp_xy * v + drag_force(cfg, vel, np.array([[wind, 0.0, 0.0]]))[0, 0]
                - drag_force(cfg, vel, np.zeros((1, 3)))[0, 0])

    lo, hi = 0.0, wind                                    # f(0) > 0 > f(wind)
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if f(mid) > 0 else (lo, mid)
    return lo


@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_wind_pushes_downwind_without_integral_action(sign):
    v = quad(integral=False)
    wind = np.array([[sign * 3.0, 0.0, 0.0]])
    for _ in range(150):
        v.step(ZERO, wind)
    expected = sign * _steady_drift(v.cfg, 3.0)
    assert abs(expected) > 0.2
    assert v.velocity[0, 0] == pytest.approx(expected, rel=0.01)
    assert np.sign(v.position[0, 0] - P0[0, 0]) == sign


def test_integral_action_rejects_the_wind_drift():
    v = quad()
    wind = np.array([[0.0, 3.0, 0.0]])
    peak = 0.0
    for _ in range(200):
        v.step(ZERO, wind)
        peak = max(peak, v.velocity[0, 1])
    assert peak > 0.2                                      # the gust did push it downwind
    assert np.linalg.norm(v.velocity) < 0.005              # and after 20 s it holds still
    assert 0.2 < v.position[0, 1] - P0[0, 1] < 2.0


def test_worlds_are_independent():
    both, alone = quad(nworld=2), quad(nworld=1)
    cmd = np.array([[3.0, -2.0, 1.0], [0.0, 0.0, 0.0]])
    wind = np.array([[0.0, 0.0, 0.0], [2.0, 1.0, 0.0]])
    for _ in range(20):
        both.step(cmd, wind)
        alone.step(cmd[:1], wind[:1])
    np.testing.assert_allclose(both.position[0], alone.position[0], atol=1e-12)
    assert np.linalg.norm(both.position[1] - P0[0]) < 0.5 < np.linalg.norm(both.position[0] - P0[0])


def test_interface_and_sync():
    v = quad(nworld=2)
    assert v.position.shape == v.velocity.shape == (2, 3) and v.attitude.shape == (2, 4)
    with pytest.raises(ValueError, match="dt"):
        v.step(np.zeros((2, 3)), np.zeros((2, 3)), dt=0.0123)
    with pytest.raises(ValueError, match="wind"):
        v.step(np.zeros((2, 3)), np.zeros((1, 3)))
    v.step([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0]], np.zeros((2, 3)))
    fresh = [mujoco.MjData(v.model) for _ in range(2)]
    v.sync(fresh)
    body = v.drone.body
    for w in range(2):
        np.testing.assert_allclose(fresh[w].xpos[body], v.position[w], atol=1e-12)
        assert v.host_data(w) is v.datas[w]


def test_reset_of_some_worlds_leaves_the_others_flying():
    v, ref = quad(nworld=2), quad(nworld=2)
    cmd = np.array([[2.0, 0.0, 0.0], [0.0, -3.0, 0.5]])
    for _ in range(10):
        v.step(cmd, None)
        ref.step(cmd, None)
    v.reset(np.array([[0.0, 0.0, 0.0], [10.0, 20.0, 30.0]]), worlds=[1])
    np.testing.assert_array_equal(v.position[1], [10.0, 20.0, 30.0])
    np.testing.assert_array_equal(v.velocity[1], 0.0)
    for _ in range(5):
        v.step(cmd, None)
        ref.step(cmd, None)
    np.testing.assert_allclose(v.position[0], ref.position[0], atol=1e-12)
