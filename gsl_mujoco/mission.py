"""Batched missions: many drones flying the paper's episode (Algorithm 1) in many plume worlds at once.

``Mission`` steps ``nplume`` Warp plume worlds and ``nplume * drones_per_plume`` drones in one call:
plume (wind + puffs), sensor, vehicle, the onboard autonomy and the RCBF, the rewards of
Sec. IV-F and the episode rules (success within d_conv, collision, the T_s / T_max budgets).

The drone never changes the gas, so one plume world can host several drones; with
``drones_per_plume = 1`` (the paper's setting) every drone has its own world.

Two ways to run:
- ``autoreset=True`` (training): an ended drone episode restarts at once (gymnasium's SAME_STEP
  convention: ``info["final_obs"]`` holds the last observation) by respawning the drone in its
  plume world; every ``plume_period`` steps all plume worlds are re-sampled (new source, obstacles
  and wind), which truncates the episodes then in flight (time-outs bootstrap, so SAC loses nothing).
- ``autoreset=False`` (evaluation): one episode per drone from a fresh plume; ended drones are
  frozen (their actions ignored, nothing more recorded) until ``all_done``.

``overlap_plume`` starts the plume's next step right after this step's sensor reads
(PlumeWorld.step_async), so that it runs while the host does the autonomy, the rewards and the
respawns, which read the plume as the sensor saw it; the results are the same bit for bit. By
default it is on where the step has somewhere to run: a GPU, or a CPU process with more than one core
(worker processes have one each). ``sor_solver`` (GPU): (threads per block, blocks per cluster) that
solve a plume world's SOR (PlumeWorld), the same numbers.
"""
from __future__ import annotations

import numpy as np

from .autonomy import AutonomyConfig, Onboard
from .config import ConfigError, PlumeConfig, RewardConfig, TaskConfig, stage_config
from .config._validate import check_int
from .config.overrides import apply_overrides
from .plume.world import PlumeWorld, cpu_threads
from .rewards import step_reward
from .scene import build_model, sample_episode, sample_spawn
from .sensing import Sensor
from .timing import BlockTimer
from .vehicle import make_vehicle
from .warp_util import device_sync, resolve_device

OUTCOMES = ("success", "collision", "timeout", "resampled")


class Mission:
    """`nplume` plume worlds x `drones_per_plume` drones; arrays over drones have leading axis W."""

    def __init__(self, stage: str | TaskConfig = "stage1", nplume: int = 1, drones_per_plume: int = 1,
                 method: str = "sac", vehicle: str | None = None, device: str = "cpu", seed: int = 0,
                 seeds=None, autoreset: bool = True, plume_period: int | None = None,
                 plume_cfg: PlumeConfig | None = None, autonomy_cfg: AutonomyConfig | None = None,
                 reward_cfg: RewardConfig | None = None, model=None, profile: bool = False,
                 autonomy_overrides: dict | None = None, overlap_plume: bool | None = None,
                 sor_solver: tuple | None = None):
        check_int("nplume", nplume, 1)
        check_int("drones_per_plume", drones_per_plume, 1)
        task = stage if isinstance(stage, TaskConfig) else stage_config(stage)
        if vehicle is not None:
            task = task.replace(vehicle=vehicle)
        self.task = task
        self.plume_cfg = task.plume_config(plume_cfg)
        task.check_domain(self.plume_cfg)
        self.nplume, self.dpp = int(nplume), int(drones_per_plume)
        self.nworld = W = self.nplume * self.dpp
        self.plume_of = np.repeat(np.arange(self.nplume), self.dpp)        # drone -> its plume world
        self.autoreset = bool(autoreset)
        self.plume_period = int(plume_period or task.episode_steps)
        check_int("plume_period", self.plume_period, 1)
        self.reward_cfg = reward_cfg or RewardConfig()
        self.autonomy_cfg = apply_overrides(
            autonomy_cfg or AutonomyConfig(flight_band=tuple(task.flight_band), v_max=task.v_max),
            autonomy_overrides)
        gpu = resolve_device(device) != "cpu"
        if overlap_plume is None:
            overlap_plume = gpu or cpu_threads() > 1
        self.overlap_plume = bool(overlap_plume)
        self.plume = PlumeWorld(self.plume_cfg, self.nplume, device, sor_solver=sor_solver)
        # with the warp backend (GPU rollouts) the sensor noise is drawn there too, for all drones at once
        on_device = self.autonomy_cfg.forward.backend == "warp"
        self.sensor = Sensor(self.autonomy_cfg.sensor, W, seed=0, device=self.plume.device if on_device else None)
        if model is None and task.vehicle == "quadrotor":     # the quadrotor flies in the MJCF scene
            model = build_model(self.plume_cfg)
        self.vehicle = make_vehicle(task.vehicle_config(self.plume_cfg), W, model)
        # per-block seconds, for the benchmarks; on a GPU each block waits for its kernels
        self.timer = BlockTimer(profile, sync=device_sync(device))
        self.onboard = Onboard(self.plume_cfg, W, method, self.autonomy_cfg, timer=self.timer,
                               device=self.plume.device)
        self.reseed(seed, seeds)
        self.obstacles = np.zeros((self.nplume, self.plume_cfg.max_obstacles, 4))
        self.counts = np.zeros(self.nplume, dtype=np.int64)
        self._gather_drone_obstacles()
        self.steps = np.zeros(W, dtype=np.int64)        # control steps of the current episode
        self.done = np.zeros(W, dtype=bool)             # evaluation mode: episode over
        self.outcome = np.full(W, "", dtype=object)
        self.plume_steps = 0
        self.obs = np.zeros((W, 15), np.float32)
        self.wind = np.zeros((W, 3))                    # the wind at each drone now [m/s]

    # --- geometry helpers ---
    def _per_plume(self, x: np.ndarray) -> np.ndarray:
        """(W, ...) drone rows -> (nplume, dpp, ...) for the plume's batched queries."""
        return x.reshape((self.nplume, self.dpp) + x.shape[1:])

    def wind_at_drones(self, r: np.ndarray) -> np.ndarray:
        return self.plume.wind_at(self._per_plume(r)).reshape(self.nworld, 3)

    def concentration_at_drones(self, r: np.ndarray) -> np.ndarray:
        return self.plume.concentration(self._per_plume(r)).reshape(self.nworld)

    def probe_at_drones(self, r: np.ndarray) -> tuple:
        """(concentration_at_drones(r), wind_at_drones(r)) from one read of the plume (PlumeWorld.probe)."""
        conc, wind = self.plume.probe(self._per_plume(r))
        return conc.reshape(self.nworld), wind.reshape(self.nworld, 3)

    @property
    def source(self) -> np.ndarray:
        """True source of each drone's plume (W,3) [m] (privileged: rewards and metrics only)."""
        return self.plume.source[self.plume_of]

    def distance_to_source(self) -> np.ndarray:
        return np.linalg.norm(self.vehicle.position - self.source, axis=1)

    def obstacle_clearance(self, r: np.ndarray) -> np.ndarray:
        """Distance from each drone centre to the nearest obstacle surface (W,) [m] (inf without any)."""
        obs = self._drone_obstacles                                       # (W,K,4)
        dx, dy, dz = (r[:, None, a] - obs[:, :, a] for a in range(3))
        d = np.sqrt((dx * dx + dy * dy) + dz * dz) - obs[:, :, 3]          # = np.linalg.norm's sum, in order
        valid = np.arange(obs.shape[1])[None, :] < self._drone_counts[:, None]
        return np.where(valid, d, np.inf).min(axis=1)

    # --- episodes ---
    def reset(self) -> np.ndarray:
        """Re-sample every plume world and spawn every drone; returns the first observations (W,15)."""
        self._resample_plumes()
        self.done[:] = False
        self.outcome[:] = ""
        idx = np.arange(self.nworld)
        self._start(idx, np.stack([self._spawn(i) for i in idx]))
        self._start_plume_step()
        return self.obs.copy()

    def reseed(self, seed: int = 0, seeds=None) -> None:
        """Restart every random stream; the next reset() follows from `seed` (or one seed per plume
        world: an int, or a numpy SeedSequence such as child p of SeedSequence(seed), which replays
        world p of a mission seeded with `seed`; only the Phase-0 search's Levy legs differ for p > 0,
        its stream taking the world's index too, planning/search.py).

        Every random draw of a world comes from that world's own streams (plume world p: layouts and
        plume seeds; drone i: spawns, vehicle disturbance, sensor noise, PF and search), so worlds
        never leak into each other and a world's episodes depend only on its own seed.
        """
        if seeds is None:
            plume_seqs = np.random.SeedSequence(int(seed)).spawn(self.nplume)
        else:
            seeds = list(seeds) if isinstance(seeds, (list, tuple)) else list(np.asarray(seeds).reshape(-1))
            if len(seeds) != self.nplume:
                raise ConfigError(f"seeds has {len(seeds)} entries, expected one per plume world ({self.nplume})")
            plume_seqs = [s if isinstance(s, np.random.SeedSequence) else np.random.SeedSequence(int(s))
                          for s in seeds]
        self.plume_rngs = [np.random.default_rng(q) for q in plume_seqs]
        drone_seqs = [np.random.SeedSequence(q.entropy, spawn_key=(*q.spawn_key, d), pool_size=q.pool_size)
                      for q in plume_seqs for d in range(self.dpp)]   # = q.spawn(dpp) of a fresh q, q unchanged
        self.drone_rngs = [np.random.default_rng(q) for q in drone_seqs]
        self.sensor.reset(self._draw_seeds(self.drone_rngs))

    @staticmethod
    def _draw_seeds(rngs: list) -> np.ndarray:
        """One 31-bit seed from each stream (Warp seeds are int32)."""
        return np.array([int(g.integers(0, 2**31 - 1)) for g in rngs], dtype=np.int64)

    def _resample_plumes(self) -> None:
        layouts = [sample_episode(g, self.task, self.plume_cfg) for g in self.plume_rngs]
        self.obstacles[:] = 0.0
        for p, lay in enumerate(layouts):
            k = len(lay["obstacles"])
            self.obstacles[p, :k] = lay["obstacles"]
            self.counts[p] = k
        seeds = self._draw_seeds(self.plume_rngs)
        self.plume.reset(seeds, np.stack([lay["source"] for lay in layouts]), self.obstacles, self.counts)
        self._gather_drone_obstacles()
        for _ in range(self.task.plume_warmup_steps):
            self.plume.step()
        self.plume_steps = 0

    def _gather_drone_obstacles(self) -> None:
        """Each drone's plume world's obstacles and counts, gathered once per layout (the safety filter
        and the collision test read them every step)."""
        self._drone_obstacles = np.ascontiguousarray(self.obstacles[self.plume_of])
        self._drone_counts = self.counts[self.plume_of]

    def _spawn(self, drone: int) -> np.ndarray:
        p = self.plume_of[drone]
        return sample_spawn(self.drone_rngs[drone], self.plume.source[p], self.obstacles[p, :self.counts[p]],
                            self.task, self.plume_cfg)

    def _start(self, idx: np.ndarray, spawns: np.ndarray) -> None:
        """Begin episodes of drones idx at spawns: vehicle, autonomy, and the first observation."""
        r0 = self.vehicle.position
        r0[idx] = spawns
        # only the starting drones draw (seeds and the first reading): the others' streams stay as
        # they are, so a drone's episodes do not depend on when the other drones' episodes end
        seeds = np.zeros(self.nworld, dtype=np.int64)
        seeds[idx] = self._draw_seeds([self.drone_rngs[i] for i in idx])
        self.vehicle.reset(r0, seeds, worlds=idx)
        self.onboard.reset(r0, idx, seeds)
        self.steps[idx] = 0
        r = self.vehicle.position
        conc, wind = self.probe_at_drones(r)
        y = np.zeros(self.nworld)
        y[idx] = self.sensor.measure(conc[idx], worlds=idx)
        self.wind[idx] = wind[idx]
        self.obs[idx] = self.onboard.initial_state(r, wind, y)[idx]

    def _start_plume_step(self) -> None:
        """With overlap_plume, launch the plume's next step now (the present stays readable)."""
        if self.overlap_plume and not self.plume.in_flight:
            self.plume.step_async()

    def step(self, actions) -> tuple:
        """One control step of every drone: (obs, reward, terminated, truncated, info), arrays over W."""
        cfg, task = self.reward_cfg, self.task
        actions = np.asarray(actions, dtype=float)
        if actions.shape != (self.nworld, 3):
            raise ConfigError(f"actions has shape {actions.shape}, expected ({self.nworld}, 3)")
        live = ~self.done
        r_prev = self.vehicle.position.copy()
        u_safe, safety = self.onboard.act(actions, r_prev, self._drone_obstacles, self._drone_counts)
        learn_mask = (safety["phase"] == 1) & live
        u_cmd = np.where(live[:, None], u_safe, 0.0)
        t = self.timer
        with t("vehicle"):
            r = self.vehicle.step(u_cmd, self.wind)
        with t("plume"):
            if self.plume.in_flight:                     # overlap_plume: started after the last reads
                self.plume.finish()
            else:
                self.plume.step()
        self.plume_steps += 1
        self.steps[live] += 1
        with t("sensor"):
            conc, wind = self.probe_at_drones(r)
            y = self.sensor.measure(conc)
            self.wind = wind
        self._start_plume_step()
        obs = self.onboard.perceive(r, wind, y, active=live)

        # episode rules (paper IV-F, V-A)
        theta = self.source
        dist = np.linalg.norm(r - theta, axis=1)
        clearance = self.obstacle_clearance(r)
        success = live & (dist < task.d_conv)
        collision = live & ~success & ((clearance < task.drone_radius) | (r[:, 2] < task.drone_radius))
        phase = self.onboard.phase
        search_out = (phase == 0) & (self.steps >= task.search_steps)
        track_out = (phase == 1) & (self.onboard.phase1_steps >= task.tracking_steps)
        timeout = live & ~success & ~collision & (search_out | track_out)
        period_over = self.autoreset and self.plume_steps >= self.plume_period
        resampled = live & ~success & ~collision & ~timeout & period_over
        terminated = success | collision
        truncated = timeout | resampled

        # R^W1 (Eq. r_emd): the PF only moves in Phase 1, so the shift is computed there only, against
        # the posterior each world had before this step's update (every Phase-1 world was updated).
        delta_w1 = np.zeros(self.nworld)
        moved = np.flatnonzero(live & (phase == 1)) if self.onboard.use_pf else np.array([], int)
        with t("reward_w1"):
            if moved.size:
                delta_w1[moved] = self.onboard.posterior_shift(moved)
        u_s = u_safe - safety["u_blend"]
        reward, terms = step_reward(cfg, delta_w1, r_prev, r, theta, u_s, success, timeout, collision)
        reward = np.where(live, reward, 0.0)

        outcome = np.full(self.nworld, "", dtype=object)
        for name, mask in (("success", success), ("collision", collision), ("timeout", timeout),
                           ("resampled", resampled)):
            outcome[mask] = name
        ended = terminated | truncated
        info = {"executed_action": (u_safe / task.v_max).astype(np.float32), "learn_mask": learn_mask,
                "outcome": outcome, "distance": dist, "clearance": clearance, "phase": phase.copy(),
                "phase1_steps": self.onboard.phase1_steps.copy(), "steps": self.steps.copy(),
                "theta_hat": self.onboard.theta_hat.copy(), "reward_terms": terms,
                "rcbf_active": safety["active"], "rcbf_correction": safety["correction"],
                "min_barrier": safety["min_barrier"], "w_act": safety["w_act"], "d_kl": self.onboard.d_kl.copy(),
                "live": live}
        self.obs = obs
        if self.autoreset:
            info["final_obs"] = obs.copy()
            if period_over:
                self._resample_plumes()
            idx = np.flatnonzero(ended)
            if idx.size:
                self._start(idx, np.stack([self._spawn(i) for i in idx]))
            self._start_plume_step()
        else:
            self.done |= ended
            self.outcome[ended] = outcome[ended]
        return self.obs.copy(), reward, terminated, truncated, info

    @property
    def all_done(self) -> bool:
        return bool(self.done.all())
