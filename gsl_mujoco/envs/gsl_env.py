"""Gymnasium view of the dm_control `gsl` tasks: the same Task, the same episodes, the same ends.

The observation is the 15-D state of Eq. (state), the task's observation dict flattened in its
order (gsl_mujoco.state.STATE_NAMES): position (3), wind (3), concentration, detection, EMGR hint (3),
KL alarm, PF entropy, void steps, inverse trace. The action is a in [-1, 1]^3.
terminated = the dm_env step is LAST with discount 0 (success, collision); truncated = LAST with
discount 1 (the time limit). info: outcome, distance_to_source (privileged, for logging only),
step, and the reward's terms.
"""
from __future__ import annotations

import gymnasium as gym
import numpy as np
from dm_env import specs

from ..tasks import gsl

__all__ = ["GSLEnv"]


def _bounds(spec) -> tuple:
    n = int(np.prod(spec.shape))
    if isinstance(spec, specs.BoundedArray):
        return (np.broadcast_to(spec.minimum, spec.shape).ravel().astype(np.float32),
                np.broadcast_to(spec.maximum, spec.shape).ravel().astype(np.float32))
    return np.full(n, -np.inf, np.float32), np.full(n, np.inf, np.float32)


class GSLEnv(gym.Env):
    """One drone in one plume world; `stage` is stage1..stage3, task_kwargs as in gsl.make."""

    metadata = {"render_modes": ["rgb_array"], "render_fps": 10}

    def __init__(self, stage: str = "stage1", render_mode: str | None = None, camera: str = "chase",
                 width: int = 320, height: int = 240, **task_kwargs):
        if render_mode not in (None, *self.metadata["render_modes"]):
            raise ValueError(f"render_mode = {render_mode!r} is not one of {[None, *self.metadata['render_modes']]}")
        self.render_mode = render_mode
        self.camera, self.width, self.height = camera, int(width), int(height)
        self.dm_env = gsl.make(stage, **task_kwargs)
        obs_spec = self.dm_env.observation_spec()
        self.observation_keys = tuple(obs_spec)
        lows, highs = zip(*(_bounds(s) for s in obs_spec.values()))
        self.observation_space = gym.spaces.Box(np.concatenate(lows), np.concatenate(highs), dtype=np.float32)
        self.action_space = gym.spaces.Box(-1.0, 1.0, shape=(3,), dtype=np.float32)
        self.metadata = dict(self.metadata, render_fps=int(round(1.0 / self.dm_env.control_timestep())))

    @property
    def task(self) -> gsl.GSLTask:
        return self.dm_env.task

    @property
    def physics(self) -> gsl.Physics:
        return self.dm_env.physics

    def _flat(self, observation) -> np.ndarray:
        return np.concatenate([np.asarray(observation[k], np.float32).ravel() for k in self.observation_keys])

    def _info(self) -> dict:
        task = self.task
        return {"outcome": task.outcome, "distance_to_source": task.distance_to_source(),
                "step": task.context.step, "reward_terms": dict(task.context.reward_terms or {})}

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        if seed is not None:
            self.task.seed(seed)
        ts = self.dm_env.reset()
        return self._flat(ts.observation), self._info()

    def step(self, action):
        ts = self.dm_env.step(np.asarray(action, np.float64))
        terminated = bool(ts.last() and ts.discount == 0.0)
        truncated = bool(ts.last() and not terminated)
        return self._flat(ts.observation), float(ts.reward), terminated, truncated, self._info()

    def render(self):
        if self.render_mode != "rgb_array":
            return None
        from ..render import render_frame

        return render_frame(self.dm_env, self.camera, self.width, self.height)

    def close(self):
        from ..render import release_renderers

        release_renderers(self.physics)
