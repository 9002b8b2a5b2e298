"""The `gsl` domain of the dm_control suite: find a gas source with a drone (paper IV, V-A).

The task is the paper's MDP for one drone: a thin dm_control view of the batched
``gsl_mujoco.mission.Mission`` with one plume world, so the suite, the gymnasium env and the
batched rollout share every rule. One control step of 0.1 s:
  1. the action a in [-1, 1]^3 gives v_RL = v_max a; the onboard autonomy blends it with the EMGR
     planner (Eq. blend; Phase 0 flies the search instead) and the RCBF makes it safe (Eq. rcbf_qp);
  2. the vehicle flies u_safe in the plume's wind (kinematic Eq. (dynamics), or the MuJoCo
     quadrotor, whose MjData is this Physics' data); the plume advances one control step;
  3. the sensor measures (Eq. observation_model), the estimators and planner update, and the 15-D
     state of Eq. (state) is the observation, split into named groups (OBSERVATIONS).

Episodes end (paper IV-F) on success ||r - theta|| < d_conv (terminal, discount 0), on a collision
with an obstacle or the ground (terminal, discount 0; the authors' simulator wrongly reported it as
a truncation), or when the search budget T_s (no detection) or the tracking budget T_max runs out
(truncation, discount 1). `task.outcome` is 'success' | 'collision' | 'timeout' | None.
`task_kwargs["method"]` selects the onboard configuration: 'sac' (default), 'emgr', 'emgr-pf-kl'.
"""
from __future__ import annotations

import collections
import dataclasses
import os

os.environ.setdefault("MUJOCO_GL", "egl")  # no display on servers: offscreen through EGL

import dm_env
import mujoco
import numpy as np
from dm_control import mujoco as dm_mujoco
from dm_control.mujoco import wrapper
from dm_control.rl import control
from dm_control.suite import base
from dm_control.utils import containers
from dm_env import specs

from .. import scene
from ..autonomy import AutonomyConfig
from ..config import ConfigError, PlumeConfig, RewardConfig, stage_config
from ..mission import Mission
from ..state import STATE_HIGH, STATE_LOW

__all__ = ["SUITE", "Physics", "GSLTask", "Environment", "make", "OBSERVATIONS", "OUTCOMES"]

SUITE = containers.TaggedTasks()
OUTCOMES = ("success", "collision", "timeout")
# Eq. (state) in its order, as named groups: the raw perception (first four), then the autonomy's.
OBSERVATIONS = collections.OrderedDict(
    [("position_normalised", 3), ("wind_normalised", 3), ("concentration_compressed", 1), ("detection", 1),
     ("emgr_hint", 3), ("kl_alarm", 1), ("pf_entropy", 1), ("void_steps", 1), ("inverse_trace", 1)])

class Physics(dm_mujoco.Physics):
    """The scene with the drone. The vehicle integrates each control step in `GSLTask.before_step`
    (the kinematic one writes its pose, the quadrotor steps this very MjData), so `step` only
    recomputes the derived quantities with one mj_forward: it never fights the vehicle's pose."""

    @classmethod
    def from_mjdata(cls, data: mujoco.MjData) -> "Physics":
        """Wrap an existing MjData (the vehicle's), sharing it rather than copying."""
        return cls(wrapper.MjData(data))

    def step(self, nstep: int = 1) -> None:
        mujoco.mj_forward(self.model.ptr, self.data.ptr)

    def drone_position(self) -> np.ndarray:
        """(3,) world position of the drone [m]."""
        return self.named.data.qpos["drone_root"][:3].copy()

    def drone_velocity(self) -> np.ndarray:
        """(3,) world linear velocity of the drone [m/s]."""
        return self.named.data.qvel["drone_root"][:3].copy()

    def drone_quaternion(self) -> np.ndarray:
        """(4,) attitude (w, x, y, z), body -> world."""
        return self.named.data.qpos["drone_root"][3:7].copy()

    def source_marker(self) -> np.ndarray:
        """(3,) where the true-source marker is drawn [m]."""
        return self.named.model.geom_pos["source"].copy()

    def obstacles(self) -> np.ndarray:
        """(K, 4) visible obstacle spheres (cx, cy, cz, r) [m]."""
        ids = scene.obstacle_geom_ids(self.model.ptr)
        on = ids[self.model.geom_rgba[ids, 3] > 0]
        return np.column_stack([self.model.geom_pos[on], self.model.geom_size[on, 0]])


@dataclasses.dataclass
class EpisodeTrace:
    """What the renderer and the logs see of the current episode (world 0). `source` is privileged."""

    step: int = 0
    seed: int = 0
    source: np.ndarray = None                  # (3,) true source theta [m]
    estimate: np.ndarray | None = None         # (3,) fused estimate theta_hat once tracking [m]
    reward_terms: dict = None
    info: dict = None                          # the Mission's last info, world 0
    path: list = dataclasses.field(default_factory=list)


class GSLTask(base.Task):
    """Gas source localisation with one drone in one plume world; see the module docstring."""

    def __init__(self, mission: Mission, random=None):
        super().__init__(random=random)
        if mission.nworld != 1 or mission.autoreset:
            raise ConfigError(f"GSLTask needs a Mission with one drone and autoreset=False, got "
                              f"nworld = {mission.nworld}, autoreset = {mission.autoreset}")
        self.mission = mission
        self.cfg = mission.task
        self.plume_cfg = mission.plume_cfg
        self.sensor_cfg = mission.autonomy_cfg.sensor
        self.context = EpisodeTrace()
        self.outcome = None
        self._obs = np.zeros(15, np.float32)
        self._reward, self._terminated, self._truncated = 0.0, False, False

    @property
    def plume(self):
        return self.mission.plume

    def seed(self, seed: int | None) -> None:
        """Restart the task's random stream: the next episodes follow from `seed`."""
        self._random = np.random.RandomState(seed)

    # --- dm_control Task interface ---
    def action_spec(self, physics):
        return specs.BoundedArray((3,), np.float64, -1.0, 1.0, name="velocity_action")

    def observation_spec(self, physics):
        spec, i = collections.OrderedDict(), 0
        for name, n in OBSERVATIONS.items():
            spec[name] = specs.BoundedArray((n,), np.float64, STATE_LOW[i:i + n].astype(np.float64),
                                            STATE_HIGH[i:i + n].astype(np.float64), name=name)
            i += n
        return spec

    def initialize_episode(self, physics):
        """Draw the episode's seed from the task's random state; the Mission samples the layout."""
        seed = int(self.random.randint(0, 2**31 - 1))
        self.mission.reseed(seed)
        self._obs = self.mission.reset()[0]
        obstacles = self.mission.obstacles[0, :self.mission.counts[0]]
        scene.place_obstacles(physics.model.ptr, obstacles)
        scene.place_marker(physics.model.ptr, "source", self.mission.source[0])
        scene.place_marker(physics.model.ptr, "estimate", None)
        mujoco.mj_forward(physics.model.ptr, physics.data.ptr)
        self.context = EpisodeTrace(seed=seed, source=self.mission.source[0].copy(),
                                    path=[self.mission.vehicle.position[0].copy()])
        self.outcome = None
        self._reward, self._terminated, self._truncated = 0.0, False, False

    def before_step(self, action, physics):
        a = np.asarray(getattr(action, "continuous_actions", action), dtype=np.float64).reshape(1, 3)
        if not np.all(np.isfinite(a)):
            raise ValueError(f"action = {a.ravel().tolist()} has non-finite entries")
        self._action = np.clip(a, -1.0, 1.0)

    def after_step(self, physics):
        """One Mission step (autonomy, RCBF, vehicle, plume, sensor, rules); markers follow."""
        obs, reward, term, trunc, info = self.mission.step(self._action)
        self._obs, self._reward = obs[0], float(reward[0])
        self._terminated, self._truncated = bool(term[0]), bool(trunc[0])
        self.outcome = info["outcome"][0] or None
        c = self.context
        c.step += 1
        c.info = {k: (v[0] if isinstance(v, np.ndarray) else v) for k, v in info.items() if k != "reward_terms"}
        c.reward_terms = {k: float(v[0]) for k, v in info["reward_terms"].items()}
        c.path.append(self.mission.vehicle.position[0].copy())
        c.source = self.mission.source[0].copy()
        c.estimate = info["theta_hat"][0].copy() if info["phase"][0] == 1 else None
        if self.cfg.vehicle == "kinematic":
            physics.data.time += self.cfg.control_dt   # the quadrotor's mj_step advances it itself
        scene.place_marker(physics.model.ptr, "source", c.source)
        self.show_estimate(physics, c.estimate)

    def show_estimate(self, physics, position) -> None:
        """Draw the estimated-source marker at `position` (3,), or hide it (None)."""
        self.context.estimate = None if position is None else np.asarray(position, dtype=float)
        scene.place_marker(physics.model.ptr, "estimate", self.context.estimate)
        mujoco.mj_kinematics(physics.model.ptr, physics.data.ptr)   # the moved markers' geom_xpos

    def distance_to_source(self) -> float:
        """||r - theta|| [m] (privileged: logging and the oracle stop only)."""
        return float(self.mission.distance_to_source()[0])

    def get_observation(self, physics):
        """Eq. (state), split into the named groups of OBSERVATIONS (flattened: STATE_NAMES order)."""
        obs, i = collections.OrderedDict(), 0
        for name, n in OBSERVATIONS.items():
            obs[name] = self._obs[i:i + n].astype(np.float64)
            i += n
        return obs

    def get_reward(self, physics):
        """Eq. (r_step) plus the terminal reward, as the Mission computed it (gsl_mujoco.rewards)."""
        return self._reward

    def get_termination(self, physics):
        """Discount 0 on success or collision; 1 when a budget (T_s search, T_max tracking) ran out."""
        if self._terminated:
            return 0.0
        return 1.0 if self._truncated else None


class Environment(control.Environment):
    """control.Environment with two fixes for this task: the step limit is the integer
    round(time_limit / control_dt) (no float off-by-one), and a success or collision on the last
    step stays terminal (discount 0) instead of being overwritten by the time limit's discount 1."""

    def __init__(self, physics, task, time_limit=float("inf"), **kwargs):
        super().__init__(physics, task, time_limit=time_limit, **kwargs)
        if time_limit != float("inf"):
            self._step_limit = int(round(time_limit / self.control_timestep()))
        task.step_limit = self._step_limit

    def step(self, action):
        if self._reset_next_step:
            return self.reset()
        self._task.before_step(action, self._physics)
        self._physics.step(self._n_sub_steps)
        self._step_count += 1
        self._task.after_step(self._physics)
        reward = self._task.get_reward(self._physics)
        observation = self._task.get_observation(self._physics)
        if self._flat_observation:
            observation = control.flatten_observation(observation)
        discount = self._task.get_termination(self._physics)
        if discount is None and self._step_count >= self._step_limit:
            discount = 1.0
            self._task.outcome = "timeout"
        if discount is None:
            return _timestep(False, reward, 1.0, observation)
        self._reset_next_step = True
        return _timestep(True, reward, discount, observation)


def _timestep(last, reward, discount, observation):
    return dm_env.TimeStep(dm_env.StepType.LAST if last else dm_env.StepType.MID, reward, discount, observation)


_ENV_KWARGS_TAKEN = ("control_timestep", "n_sub_steps")


def make(stage: str, random=None, vehicle: str = "kinematic", method: str = "sac", stability_class: str = "D",
         obstacles=(3, 5), device: str = "cpu", task_config: dict | None = None,
         plume_config: PlumeConfig | None = None, autonomy_config: AutonomyConfig | None = None,
         reward_config: RewardConfig | None = None, environment_kwargs: dict | None = None) -> Environment:
    """The dm_env of `stage` (stage1..stage3). `task_config`: TaskConfig fields to change;
    environment_kwargs go to control.Environment (time_limit [s] defaults to (T_s + T_max) dt)."""
    cfg = stage_config(stage, vehicle=vehicle, stability_class=stability_class,
                       obstacle_count=tuple(obstacles), **(task_config or {}))
    env_kwargs = dict(environment_kwargs or {})
    taken = sorted(set(env_kwargs) & set(_ENV_KWARGS_TAKEN))
    if taken:
        raise ConfigError(f"environment_kwargs {taken} are fixed by the task (control step "
                          f"{cfg.control_dt} s = TaskConfig.control_dt); allowed: time_limit, flat_observation, "
                          f"legacy_step")
    env_kwargs.setdefault("time_limit", cfg.time_limit)
    plume_cfg = cfg.plume_config(plume_config)
    model = scene.build_model(plume_cfg, timestep=cfg.control_dt if cfg.vehicle == "kinematic" else None)
    mission = Mission(cfg, nplume=1, method=method, device=device, autoreset=False, plume_cfg=plume_config,
                      autonomy_cfg=autonomy_config, reward_cfg=reward_config, model=model)
    physics = Physics.from_mjdata(mission.vehicle.datas[0])
    task = GSLTask(mission, random=random)
    return Environment(physics, task, control_timestep=cfg.control_dt, **env_kwargs)


def _stage_factory(stage: str):
    def factory(time_limit=None, random=None, environment_kwargs=None, **task_kwargs):
        env_kwargs = dict(environment_kwargs or {})
        if time_limit is not None:
            env_kwargs["time_limit"] = time_limit
        return make(stage, random=random, environment_kwargs=env_kwargs, **task_kwargs)

    factory.__name__ = stage
    factory.__doc__ = f"The {stage} task of the curriculum (paper IV-D, V-A); kwargs as in `make`."
    return factory


for _stage in ("stage1", "stage2", "stage3"):
    SUITE.add("curriculum")(_stage_factory(_stage))
