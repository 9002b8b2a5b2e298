"""A gymnasium VectorEnv over the batched Mission: many drones, many plume worlds, one call per step.

Observation: the 15-D state of Eq. (state) per drone; action: a in [-1,1]^3 (v_RL = v_max a).
Autoreset mode SAME_STEP: when a drone's episode ends, the returned observation is already the
first one of its next episode and ``info["final_obs"]`` holds the last one (with the mask
``info["_final_obs"]``). ``info["executed_action"]`` is u_safe / v_max (what the paper trains on)
and ``info["learn_mask"]`` marks Phase 1 transitions (Algorithm 1 stores only those).
"""
from __future__ import annotations

import gymnasium as gym
import numpy as np
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from ..mission import Mission
from .workers import MissionWorkers, plume_seeds
from ..state import STATE_HIGH, STATE_LOW


class GSLVectorEnv(VectorEnv):
    """`num_plumes` plume worlds x `drones_per_plume` drones = num_envs sub-environments
    (``num_envs``, as gymnasium.make_vec passes it, sets num_plumes = num_envs / drones_per_plume).
    ``workers`` > 1 steps blocks of plume worlds in that many processes (same results).
    ``max_episode_steps`` (passed by gymnasium.make_vec from the registration) is not needed: the
    Mission's own budgets T_s + T_max end every episode."""

    metadata = {"autoreset_mode": AutoresetMode.SAME_STEP, "render_modes": []}

    def __init__(self, stage: str = "stage1", num_plumes: int = 1, drones_per_plume: int = 1,
                 vehicle: str = "kinematic", device: str = "cpu", method: str = "sac", seed: int = 0,
                 plume_period: int | None = None, num_envs: int | None = None, workers: int = 1,
                 max_episode_steps: int | None = None, **mission_kwargs):
        if num_envs is not None:
            if num_envs % drones_per_plume:
                raise ValueError(f"num_envs = {num_envs} is not a multiple of drones_per_plume = {drones_per_plume}")
            num_plumes = num_envs // drones_per_plume
        kwargs = dict(stage=stage, drones_per_plume=drones_per_plume, vehicle=vehicle, device=device,
                      method=method, autoreset=True, plume_period=plume_period, **mission_kwargs)
        # Per-plume seeds derived from `seed` alike for one process and for `workers` processes.
        if workers > 1:
            self.mission = MissionWorkers(workers, num_plumes, seed, **kwargs)
        else:
            self.mission = Mission(nplume=num_plumes, seeds=plume_seeds(seed, num_plumes), **kwargs)
        self.num_envs = self.mission.nworld
        self.num_plumes = num_plumes
        self.single_observation_space = gym.spaces.Box(STATE_LOW, STATE_HIGH, dtype=np.float32)
        self.single_action_space = gym.spaces.Box(-1.0, 1.0, shape=(3,), dtype=np.float32)
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        if seed is not None:
            self.mission.reseed(seeds=plume_seeds(int(seed), self.num_plumes))
            self.action_space.seed(int(seed))
        obs = self.mission.reset()
        return obs, {}

    def step(self, actions):
        obs, reward, terminated, truncated, info = self.mission.step(np.asarray(actions))
        ended = terminated | truncated
        info["_final_obs"] = ended
        info["_outcome"] = ended
        return obs, reward.astype(np.float64), terminated, truncated, info

    def close(self, **kwargs):
        if isinstance(self.mission, MissionWorkers):
            self.mission.close()
