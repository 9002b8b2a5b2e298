"""mujoco (float64, CPU) and mujoco_warp (float32, Warp) fly the same quadrotor the same way.

The controller-kernel test compiles one small Warp module (seconds, cached). The trajectory test
compiles MuJoCo Warp's pipeline: measured 30 s cold and ~9 s with Warp's kernel cache on 'cpu'
under load, so it is marked slow.
"""
import os

import mujoco
import numpy as np
import pytest

from gsl_mujoco.config import VehicleConfig
from gsl_mujoco.models import MODELS_DIR
from gsl_mujoco.vehicle import CascadedController, DroneModel, drag_force, make_vehicle

SCENE = (f'<mujoco><include file="{MODELS_DIR}/quadrotor.xml"/>'
         '<worldbody><geom type="plane" size="300 300 0.1"/></worldbody></mujoco>')
DEVICE = os.environ.get("GSL_VEHICLE_TEST_DEVICE", "cpu")   # "cuda" on a GPU machine


def random_states(rng, n):
    q = rng.normal(size=(n, 4)) * [1.0, 0.2, 0.2, 0.2]
    q[:, 0] = np.abs(q[:, 0])
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    return dict(cmd=rng.uniform(-10, 10, (n, 3)), vel=rng.uniform(-6, 6, (n, 3)), quat=q,
                omega=rng.uniform(-2, 2, (n, 3)), wind=rng.uniform(-4, 4, (n, 3)),
                integral=rng.uniform(-2, 2, (n, 3)))


def test_controller_kernel_matches_the_numpy_controller():
    wp = pytest.importorskip("warp")
    from gsl_mujoco.vehicle.mjwarp_backend import _control, _params
    from gsl_mujoco.vehicle.quadrotor import clip_speed
    from gsl_mujoco.warp_util import init_warp

    init_warp()
    model = mujoco.MjModel.from_xml_string(SCENE)
    cfg = VehicleConfig(kind="quadrotor")
    dr = DroneModel.from_model(model)
    n = 256
    s = random_states(np.random.default_rng(3), n)
    ref = CascadedController(cfg, dr, n)
    ref.integral = s["integral"].copy()
    thrust_ref = ref(clip_speed(s["cmd"], cfg.v_max), s["vel"], s["quat"], s["omega"], cfg.physics_dt)
    drag_ref = drag_force(cfg, s["vel"], s["wind"])

    qpos = np.zeros((n, model.nq))
    qpos[:, dr.qpos + 3:dr.qpos + 7] = s["quat"]
    qvel = np.zeros((n, model.nv))
    qvel[:, dr.dof:dr.dof + 3], qvel[:, dr.dof + 3:dr.dof + 6] = s["vel"], s["omega"]
    f32 = dict(dtype=wp.float32, device=DEVICE)
    integral = wp.array(s["integral"].astype(np.float32), dtype=wp.vec3, device=DEVICE)
    ctrl = wp.zeros((n, model.nu), **f32)
    xfrc = wp.zeros((n, model.nbody), dtype=wp.spatial_vector, device=DEVICE)
    wp.launch(_control, dim=n, device=DEVICE, inputs=[
        _params(cfg, dr), wp.array(s["cmd"].astype(np.float32), dtype=wp.vec3, device=DEVICE),
        wp.array(s["wind"].astype(np.float32), dtype=wp.vec3, device=DEVICE),
        wp.array(qpos.astype(np.float32), **f32), wp.array(qvel.astype(np.float32), **f32),
        integral, ctrl, xfrc])
    np.testing.assert_allclose(ctrl.numpy()[:, dr.ctrl], thrust_ref, atol=2e-3)   # N, float32 round-off
    np.testing.assert_allclose(xfrc.numpy()[:, dr.body, :3], drag_ref, atol=1e-4)
    np.testing.assert_allclose(integral.numpy(), ref.integral, atol=1e-5)
    assert np.abs(thrust_ref - dr.hover_thrusts).max() > 1.0   # the states exercise the controller
    assert np.any(thrust_ref == 0.0) and np.any(thrust_ref == dr.thrust_max)   # and its clipping


@pytest.mark.slow
def test_trajectories_agree_between_backends():
    nworld = 3
    cpu = make_vehicle(VehicleConfig(kind="quadrotor"), nworld, mujoco.MjModel.from_xml_string(SCENE))
    gpu = make_vehicle(VehicleConfig(kind="quadrotor", backend="mujoco_warp", device=DEVICE), nworld,
                       mujoco.MjModel.from_xml_string(SCENE))
    start = np.array([[50.0, 50.0, 20.0], [200.0, 30.0, 10.0], [20.0, 100.0, 45.0]])
    np.testing.assert_allclose(cpu.reset(start), gpu.reset(start), atol=1e-5)
    rng = np.random.default_rng(0)
    for k in range(20):                                   # 2 s of aggressive commands in gusts
        cmd, wind = rng.uniform(-6, 6, (nworld, 3)), rng.uniform(-3, 3, (nworld, 3))
        p_cpu, p_gpu = cpu.step(cmd, wind), gpu.step(cmd, wind)
        np.testing.assert_allclose(p_gpu, p_cpu, atol=1e-3)
    np.testing.assert_allclose(gpu.velocity, cpu.velocity, atol=2e-3)
    np.testing.assert_allclose(gpu.attitude, cpu.attitude, atol=1e-3)
    assert np.linalg.norm(p_cpu - start, axis=1).min() > 1.0     # they really flew
    # resetting one world leaves the others flying, on both backends alike
    cpu.reset(start, worlds=[1])
    gpu.reset(start, worlds=[1])
    np.testing.assert_allclose(gpu.position[1], start[1], atol=1e-5)
    for k in range(5):
        cmd, wind = rng.uniform(-6, 6, (nworld, 3)), rng.uniform(-3, 3, (nworld, 3))
        p_cpu, p_gpu = cpu.step(cmd, wind), gpu.step(cmd, wind)
    np.testing.assert_allclose(p_gpu, p_cpu, atol=1e-3)
    host = gpu.host_data(2)
    np.testing.assert_allclose(host.xpos[gpu.drone.body], p_gpu[2], atol=1e-5)
    # worlds are independent on the batched backend too: world 0 alone flies the same path
    one = make_vehicle(VehicleConfig(kind="quadrotor", backend="mujoco_warp", device=DEVICE), 1,
                       mujoco.MjModel.from_xml_string(SCENE))
    one.reset(start[:1])
    rng = np.random.default_rng(0)
    for k in range(25):
        cmd, wind = rng.uniform(-6, 6, (nworld, 3)), rng.uniform(-3, 3, (nworld, 3))
        p_one = one.step(cmd[:1], wind[:1])
    np.testing.assert_allclose(p_one[0], p_gpu[0], atol=1e-5)
