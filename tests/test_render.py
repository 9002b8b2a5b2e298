"""Offscreen rendering: frames are not blank, the plume and the path are drawn where they are, the
estimate marker appears once set, videos are written."""
import imageio.v2 as imageio
import numpy as np
import pytest

from gsl_mujoco.config import PlumeConfig
from gsl_mujoco.envs.gsl_env import GSLEnv
from gsl_mujoco.render import puff_colours, render_frame, write_video

FAST_PLUME = PlumeConfig(grid=(16, 8, 8), sor_iterations=4, puff_capacity=128)
W, H = 96, 72


@pytest.fixture(scope="module")
def env():
    e = GSLEnv("stage1", render_mode="rgb_array", camera="top", width=W, height=H,
               plume_config=FAST_PLUME, task_config={"plume_warmup_steps": 100})
    e.reset(seed=0)
    yield e
    e.close()


def test_frames_are_not_blank(env):
    for cam in ("top", "chase", "overview"):
        f = render_frame(env, cam, W, H)
        assert f.shape == (H, W, 3) and f.dtype == np.uint8
        assert f.std() > 10.0
    assert env.render().shape == (H, W, 3)


def test_plume_is_drawn_in_a_region(env):
    assert env.task.plume.puff_snapshot(0)["mass"].size > 10
    with_puffs = render_frame(env, "top", W, H).astype(int)
    without = render_frame(env, "top", W, H, plume=False).astype(int)
    changed = np.abs(with_puffs - without).sum(axis=2) > 0
    assert changed.any(), "the puffs changed no pixel"
    # Localised: the plume of 10 s covers part of the 256 x 128 m domain, not the whole frame.
    assert changed.mean() < 0.5
    rows, cols = np.nonzero(changed)
    assert np.ptp(cols) < 0.8 * W
    # ... and it lies around the source: the source, projected by the top camera's pinhole (looking
    # straight down, image right = +x, image up = +y), falls inside the changed region's box.
    model = env.physics.model.ptr
    cam = model.camera("top")
    src = env.task.context.source
    f = (H / 2) / np.tan(np.radians(model.cam_fovy[cam.id]) / 2)     # focal length [px]
    depth = cam.pos[2] - src[2]
    col = W / 2 + f * (src[0] - cam.pos[0]) / depth
    row = H / 2 - f * (src[1] - cam.pos[1]) / depth
    assert rows.min() - 1 <= row <= rows.max() + 1 and cols.min() - 1 <= col <= cols.max() + 1


def test_path_and_estimate_are_drawn(env):
    env.reset(seed=1)
    for _ in range(20):
        env.step(np.array([1.0, 0.0, 0.0], np.float32))
    for cam in ("chase", "top"):
        a = render_frame(env, cam, W, H, plume=False)
        b = render_frame(env, cam, W, H, plume=False, path=False)
        assert np.any(a != b), f"the path is not drawn on the {cam} camera"
    blue = lambda f: ((f[..., 2] > 150) & (f[..., 0] < 100) & (f[..., 1] < 160)).sum()  # noqa: E731
    before = render_frame(env, "top", 4 * W, 4 * H, plume=False, path=False)
    env.task.show_estimate(env.physics, env.task.context.source + np.array([20.0, 10.0, 0.0]))
    after = render_frame(env, "top", 4 * W, 4 * H, plume=False, path=False)
    assert blue(after) > blue(before) + 3


def test_puff_colours_rise_with_concentration():
    rgba = puff_colours(np.array([1e-6, 1e-4, 1e-2]), 1e-5, 1e-2)
    assert np.all(np.diff(rgba[:, 3]) > 0)               # denser puffs are more opaque
    assert rgba[0, 1] < rgba[2, 1]                         # viridis: purple -> yellow


def test_unknown_camera_lists_the_cameras(env):
    with pytest.raises(ValueError, match="cameras:.*chase"):
        render_frame(env, "side", W, H)


def test_write_video_roundtrip(tmp_path):
    frames = [np.full((48, 64, 3), 20 * k, np.uint8) for k in range(6)]
    out = tmp_path / "v.mp4"
    write_video(frames, out, fps=10)
    back = imageio.mimread(out)
    assert len(back) == 6 and back[0].shape == (48, 64, 3)
    assert back[5].mean() > back[0].mean() + 50
