"""The `gsl` domain of the dm_control suite: find a gas source with a drone (paper IV-A, IV-F, V-A).

One control step of 0.1 s (Task.before_step -> Physics.step -> Task.after_step):
  1. the action a in [-1, 1]^3 becomes a velocity command through `command_fn(action, context)`,
     by default u = v_max a (paper IV-A-2); the onboard autonomy and the safety layer plug in here;
  2. the vehicle flies the command in the plume's wind at the drone (kinematic Eq. (dynamics), or
     the MuJoCo quadrotor, whose MjData is this Physics' data);
  3. the plume world advances one control step, the sensor measures at the new position
     (Eq. observation_model), and the episode's outcome is decided.

Episodes end (paper IV-F) on success ||r - theta|| < d_conv (terminal, discount 0), on a collision
with an obstacle or the ground (terminal, discount 0; the authors' simulator wrongly reported it as
a truncation), or at the time limit of T_s + T_max control steps (truncation, discount 1).
`task.outcome` is 'success' | 'collision' | 'timeout' | None.
"""
from __future__ import annotations

import collections
import dataclasses
import math
import os
from typing import Callable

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

from .. import rewards, scene, sensing
from ..config import (ConfigError, PlumeConfig, RewardConfig, SensorConfig, TaskConfig, stage_config)
from ..plume.world import PlumeWorld
from ..vehicle import make_vehicle

__all__ = ["SUITE", "Physics", "GSLTask", "Environment", "StepContext", "velocity_command", "make",
           "BASE_OBSERVATIONS", "OUTCOMES"]

SUITE = containers.TaggedTasks()
OUTCOMES = ("success", "collision", "timeout")
# The raw perception of Eq. (state), in this order (all in [0, 1]).
BASE_OBSERVATIONS = collections.OrderedDict(
    [("position_normalised", 3), ("wind_normalised", 3), ("concentration_compressed", 1), ("detection", 1)])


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


def velocity_command(action: np.ndarray, context: "StepContext") -> np.ndarray:
    """The default command_fn: v^RL = v_max a (paper IV-A-2), (W, 3) -> (W, 3) [m/s]."""
    return context.cfg.v_max * action


@dataclasses.dataclass
class StepContext:
    """What the hooks (command_fn, extra_observation_fn) and the renderer see; arrays have a world
    axis W = 1. `source` is privileged (rewards, rendering): it must never enter an observation.
    The onboard autonomy may set `estimate` (W, 3), `delta_w1` (W,) and the safety layer
    `u_safety` (W, 3); they feed the marker and the reward."""

    cfg: TaskConfig
    plume_cfg: PlumeConfig
    sensor_cfg: SensorConfig
    plume: PlumeWorld
    vehicle: object
    step: int = 0                      # control steps since the episode began
    seed: int = 0                      # the episode's seed
    source: np.ndarray = None          # (W, 3) true source theta [m] (privileged)
    obstacles: np.ndarray = None       # (W, K, 4) spheres (cx, cy, cz, r) [m]
    counts: np.ndarray = None          # (W,) obstacles per world
    position: np.ndarray = None        # (W, 3) drone position [m]
    velocity: np.ndarray = None        # (W, 3) drone velocity [m/s]
    wind: np.ndarray = None            # (W, 3) wind at the drone [m/s]
    y: np.ndarray = None               # (W,) sensor reading [kg/m^3], Eq. (observation_model)
    signal: np.ndarray = None          # (W,) c^sig = [y - b]^+
    detected: np.ndarray = None        # (W,) bool c^det
    compressed: np.ndarray = None      # (W,) c~ of Eq. (state)
    action: np.ndarray = None          # (W, 3) last action
    u_cmd: np.ndarray = None           # (W, 3) last velocity command [m/s]
    estimate: np.ndarray | None = None  # (W, 3) estimated source, set by the autonomy
    delta_w1: np.ndarray = None        # (W,) posterior shift of Eq. (r_emd), set by the autonomy
    u_safety: np.ndarray = None        # (W, 3) barrier correction u_S, set by the safety layer
    reward_terms: dict = None          # the terms of the last reward (logging)
    path: list = dataclasses.field(default_factory=list)  # drone positions (3,) of this episode


class GSLTask(base.Task):
    """Gas source localisation in one plume world (W = 1); see the module docstring."""

    def __init__(self, cfg: TaskConfig, vehicle, plume_cfg: PlumeConfig | None = None,
                 sensor_cfg: SensorConfig | None = None, reward_cfg: RewardConfig | None = None,
                 random=None, device: str = "cpu", command_fn: Callable | None = None,
                 extra_observation_fn: Callable | None = None, extra_observation_spec: dict | None = None):
        super().__init__(random=random)
        self.cfg = cfg
        self.plume_cfg = cfg.plume_config(plume_cfg)
        cfg.check_domain(self.plume_cfg)
        self.sensor_cfg = sensor_cfg or SensorConfig()
        self.reward_cfg = reward_cfg or RewardConfig()
        self.vehicle = vehicle
        self.command_fn = command_fn or velocity_command
        if (extra_observation_fn is None) != (extra_observation_spec is None):
            raise ConfigError("extra_observation_fn and extra_observation_spec must be given together "
                              "(the spec: an OrderedDict name -> dm_env.specs.Array)")
        clash = set(extra_observation_spec or {}) & set(BASE_OBSERVATIONS)
        if clash:
            raise ConfigError(f"extra_observation_spec redefines {sorted(clash)}; "
                              f"base observations: {list(BASE_OBSERVATIONS)}")
        self.extra_observation_fn = extra_observation_fn
        self.extra_observation_spec = collections.OrderedDict(extra_observation_spec or {})
        self.plume = PlumeWorld(self.plume_cfg, 1, device)
        self.sensor = sensing.Sensor(self.sensor_cfg, 1, seed=0)
        self.step_limit = math.inf   # set by Environment: the time limit in control steps
        self.outcome = None
        self.episode = None
        self.context = StepContext(cfg=cfg, plume_cfg=self.plume_cfg, sensor_cfg=self.sensor_cfg,
                                   plume=self.plume, vehicle=vehicle)
        self._clear_measurement()

    def seed(self, seed: int | None) -> None:
        """Restart the task's random stream: the next episodes follow from `seed`."""
        self._random = np.random.RandomState(seed)

    def _clear_measurement(self) -> None:
        c = self.context
        c.position = c.velocity = c.wind = np.zeros((1, 3))
        c.y = c.signal = c.compressed = np.zeros(1)
        c.detected = np.zeros(1, dtype=bool)

    # --- dm_control Task interface ---
    def action_spec(self, physics):
        return specs.BoundedArray((3,), np.float64, -1.0, 1.0, name="velocity_action")

    def observation_spec(self, physics):
        spec = collections.OrderedDict(
            (k, specs.BoundedArray((n,), np.float64, 0.0, 1.0, name=k)) for k, n in BASE_OBSERVATIONS.items())
        spec.update(self.extra_observation_spec)
        return spec

    def initialize_episode(self, physics):
        """Sample the layout from the task's random state; reset plume, sensor, vehicle and markers."""
        seed = int(self.random.randint(0, 2**31 - 1))
        # Independent streams for the layout, the plume, the sensor and the vehicle (31-bit: Warp seeds are int32).
        s_scene, s_plume, s_sensor, s_vehicle = (int(s) & 0x7FFFFFFF for s in np.random.SeedSequence(seed).generate_state(4))
        ep = scene.sample_episode(np.random.default_rng(s_scene), self.cfg, self.plume_cfg)
        self.episode = ep
        k = len(ep["obstacles"])
        c = self.context
        c.seed, c.step, c.estimate, c.reward_terms = seed, 0, None, None
        c.source = ep["source"][None].copy()
        c.obstacles = ep["obstacles"][None].copy()
        c.counts = np.array([k], dtype=np.int32)
        c.delta_w1, c.u_safety = np.zeros(1), np.zeros((1, 3))
        c.action, c.u_cmd = np.zeros((1, 3)), np.zeros((1, 3))
        self.plume.reset(np.array([s_plume]), c.source, c.obstacles, c.counts)
        self.sensor.reset(s_sensor)
        scene.place_obstacles(physics.model.ptr, ep["obstacles"])
        scene.place_marker(physics.model.ptr, "source", ep["source"])
        scene.place_marker(physics.model.ptr, "estimate", None)
        self.vehicle.reset(ep["spawn"][None], seeds=np.array([s_vehicle]))
        for _ in range(self.cfg.plume_warmup_steps):
            self.plume.step()
        self.outcome = None
        c.path = []
        self._sense()

    def before_step(self, action, physics):
        """Action -> command (command_fn) -> the vehicle flies one control step in the local wind."""
        a = np.asarray(getattr(action, "continuous_actions", action), dtype=np.float64).reshape(1, 3)
        if not np.all(np.isfinite(a)):
            raise ValueError(f"action = {a.ravel().tolist()} has non-finite entries")
        c = self.context
        c.action = np.clip(a, -1.0, 1.0)
        c.u_cmd = np.asarray(self.command_fn(c.action, c), dtype=np.float64).reshape(1, 3)
        self.vehicle.step(c.u_cmd, c.wind, self.cfg.control_dt)
        if self.cfg.vehicle == "kinematic":
            physics.data.time += self.cfg.control_dt   # the quadrotor's mj_step advances it itself

    def after_step(self, physics):
        """Plume step, measurement at the new position, outcome, markers."""
        self.plume.step()
        c = self.context
        c.step += 1
        if self.plume_cfg.source_drift:
            c.source = np.asarray(self.plume.source, dtype=np.float64).reshape(1, 3).copy()
            scene.place_marker(physics.model.ptr, "source", c.source[0])
        if c.estimate is not None:
            scene.place_marker(physics.model.ptr, "estimate", np.asarray(c.estimate).reshape(-1, 3)[0])
        if self.plume_cfg.source_drift or c.estimate is not None:
            mujoco.mj_kinematics(physics.model.ptr, physics.data.ptr)   # the moved markers' geom_xpos
        self._sense()
        self.outcome = self._decide_outcome()

    def _sense(self):
        """Position, wind and the sensor reading at the drone (Eq. observation_model)."""
        c = self.context
        c.position = np.asarray(self.vehicle.position, dtype=np.float64).reshape(1, 3)
        c.velocity = np.asarray(self.vehicle.velocity, dtype=np.float64).reshape(1, 3)
        points = c.position[:, None, :]
        c.wind = np.asarray(self.plume.wind_at(points), dtype=np.float64).reshape(1, 3)
        true_conc = np.asarray(self.plume.concentration(points), dtype=np.float64).reshape(1)
        c.y = np.asarray(self.sensor.measure(true_conc), dtype=np.float64).reshape(1)
        c.signal = np.asarray(sensing.signal(c.y, self.sensor_cfg), dtype=np.float64).reshape(1)
        c.detected = np.asarray(sensing.detected(c.signal, self.sensor_cfg), dtype=bool).reshape(1)
        c.compressed = np.asarray(sensing.compress(c.signal, self.sensor_cfg), dtype=np.float64).reshape(1)
        c.path.append(c.position[0].copy())

    def collided(self) -> bool:
        """The drone's sphere (radius drone_radius) touches an obstacle sphere or the ground (z = 0)."""
        p = self.context.position[0]
        r = self.cfg.drone_radius
        obs = self.context.obstacles[0, :self.context.counts[0]]
        gap = np.linalg.norm(obs[:, :3] - p, axis=1) - obs[:, 3]
        return bool(p[2] < r or np.any(gap < r))

    def distance_to_source(self) -> float:
        """||r - theta|| [m] (privileged: logging and the oracle stop only)."""
        return float(np.linalg.norm(self.context.position[0] - self.context.source[0]))

    def _decide_outcome(self):
        """A collision wins over a success in the same step (a crash never counts as a find)."""
        if self.collided():
            return "collision"
        if self.distance_to_source() < self.cfg.d_conv:
            return "success"
        if self.context.step >= self.step_limit:
            return "timeout"
        return None

    def get_observation(self, physics):
        """The raw perception of Eq. (state): r~ = r / L, u~ = [u / u_max^w]_-1^1 / 2 + 1/2, c~, c^det;
        then the entries of `extra_observation_fn(context)` (the rest of the 15-D state)."""
        c = self.context
        domain = np.asarray(self.plume_cfg.domain, dtype=np.float64)
        obs = collections.OrderedDict()
        obs["position_normalised"] = np.clip(c.position[0] / domain, 0.0, 1.0)
        obs["wind_normalised"] = np.clip(c.wind[0] / self.cfg.wind_scale, -1.0, 1.0) / 2.0 + 0.5
        obs["concentration_compressed"] = np.clip(c.compressed, 0.0, 1.0).astype(np.float64)
        obs["detection"] = c.detected.astype(np.float64)
        if self.extra_observation_fn is not None:
            extra = self.extra_observation_fn(c)
            for name, spec in self.extra_observation_spec.items():
                obs[name] = np.asarray(extra[name], dtype=spec.dtype).reshape(spec.shape)
        return obs

    def get_reward(self, physics):
        """The paper's step reward Eq. (r_step) plus the terminal reward (gsl_mujoco.rewards.step_reward):
        R^W1 from context.delta_w1 (0 until the autonomy sets it), R^prog with the true source
        (privileged), R^safe from context.u_safety (0 without the safety layer)."""
        c = self.context
        prev = c.path[-2] if len(c.path) > 1 else c.path[-1]
        total, terms = rewards.step_reward(
            self.reward_cfg, np.asarray(c.delta_w1, dtype=np.float64).reshape(1), prev[None], c.position,
            c.source, np.asarray(c.u_safety, dtype=np.float64).reshape(1, 3),
            np.array([self.outcome == "success"]), np.array([self.outcome == "timeout"]),
            np.array([self.outcome == "collision"]))
        c.reward_terms = {k: float(v[0]) for k, v in terms.items()}
        return float(total[0])

    def get_termination(self, physics):
        """Discount 0 on success or collision (true terminal states); None otherwise (the time limit
        is a truncation with discount 1, handled by Environment)."""
        return 0.0 if self.outcome in ("success", "collision") else None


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
        if discount is None:
            return _timestep(False, reward, 1.0, observation)
        self._reset_next_step = True
        return _timestep(True, reward, discount, observation)


def _timestep(last, reward, discount, observation):
    return dm_env.TimeStep(dm_env.StepType.LAST if last else dm_env.StepType.MID, reward, discount, observation)


_ENV_KWARGS_TAKEN = ("control_timestep", "n_sub_steps")


def make(stage: str, random=None, vehicle: str = "kinematic", stability_class: str = "D",
         obstacles=(3, 5), device: str = "cpu", task_config: dict | None = None,
         plume_config: PlumeConfig | None = None, sensor_config: SensorConfig | None = None,
         reward_config: RewardConfig | None = None, command_fn: Callable | None = None,
         extra_observation_fn: Callable | None = None, extra_observation_spec: dict | None = None,
         environment_kwargs: dict | None = None) -> Environment:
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
    vcfg = cfg.vehicle_config(plume_cfg)
    model = scene.build_model(plume_cfg, timestep=cfg.control_dt if cfg.vehicle == "kinematic" else None)
    veh = make_vehicle(vcfg, nworld=1, model=model)
    physics = Physics.from_mjdata(veh.datas[0])
    task = GSLTask(cfg, veh, plume_cfg=plume_cfg, sensor_cfg=sensor_config, reward_cfg=reward_config,
                   random=random, device=device, command_fn=command_fn,
                   extra_observation_fn=extra_observation_fn, extra_observation_spec=extra_observation_spec)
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
