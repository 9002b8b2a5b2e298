"""Constants of the tasks: episode rules and the curriculum stages (paper IV-D, IV-F, V-A).

Each default names its source: paper, sim (authors' simulator) or ours (with the reason).
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass

from ._validate import ConfigError, check_choice, check_int, check_positive, check_range, check_vector
from .plume import STABILITY_CLASSES, PlumeConfig
from .vehicle import VEHICLE_KINDS, VehicleConfig

__all__ = ["TaskConfig", "STAGES", "stage_config"]


def _check_interval(name: str, value, lo=None, hi=None) -> None:
    """A (low, high) pair with lo <= low <= high <= hi."""
    check_vector(name, value, 2)
    check_range(f"{name}[0]", value[0], lo, hi)
    check_range(f"{name}[1]", value[1], value[0], hi)


@dataclass(frozen=True)
class TaskConfig:
    """One curriculum stage: where the source and the drone start, how an episode ends.

    Lengths in m, times in s, speeds in m/s. The domain and the plume physics come from
    `PlumeConfig` (see `plume_config`); this dataclass holds what the task adds on top.
    """

    name: str = "stage1"
    # --- source (paper V-A; curriculum IV-D) ---
    source_region: tuple = (80.0, 40.0)        # x, y extents of the centred source region [m] (paper: Stage 1)
    source_height: tuple = (0.0, 12.0)         # source z range [m] (sim)
    source_drift: bool = False                 # OU drift of the source (paper: Stage 3 only)
    drift_theta: float = 0.03                  # theta_OU [1/s] (paper V-A)
    drift_sigma: float = 0.4                   # sigma_OU [m/sqrt(s)] (paper V-A)
    # --- obstacles (paper V-A, sim) ---
    obstacle_count: tuple = (3, 5)             # spheres per episode, inclusive range (paper V-A)
    obstacle_radius: tuple = (5.0, 12.0)       # sphere radius range [m] (sim)
    # Sphere centre height range [m] (ours: the spheres stand in the lower flight band, where the
    # source and the plume are; a centre below its radius makes a dome on the ground).
    obstacle_height: tuple = (0.0, 30.0)
    # Clearance of the source outside every sphere surface [m] (ours: about one release jitter
    # std of 1.5 m plus slack, so releases start outside the solid).
    source_clearance: float = 2.0
    # --- drone spawn (sim; the authors always spawned at one point, here it is sampled) ---
    spawn_source_distance: float = 30.0        # minimum horizontal spawn-source distance [m] (sim)
    spawn_obstacle_clearance: float = 5.0      # minimum distance from the spawn to any sphere surface [m] (sim)
    flight_band: tuple = (4.0, 60.0)           # admissible drone altitude [m] (paper V-A)
    spawn_height: tuple = (4.0, 60.0)          # spawn altitude range [m] (ours: the whole flight band)
    spawn_margin: float = 2.0                  # spawn distance from the side walls [m] (ours)
    max_tries: int = 1000                      # rejection-sampling attempts per sampled item (ours)
    # --- episode (paper IV-F, V-A) ---
    search_steps: int = 1000                   # T_s control steps of Phase 0 (paper V-A)
    tracking_steps: int = 2000                 # T_max control steps of Phase 1 (paper V-A)
    control_dt: float = 0.1                    # control step [s] (paper V-A)
    d_conv: float = 5.0                        # success radius ||r - theta|| < d_conv [m] (paper V-A)
    v_max: float = 8.0                         # velocity command bound: v = v_max a [m/s] (paper IV-A-2, V-A)
    drone_radius: float = 0.3                  # collision radius of the drone [m] (ours: small quadrotor)
    wind_scale: float = 5.0                    # u_max^w of the wind feature of Eq. (state) [m/s] (sim)
    # Control steps the plume runs before the drone starts (ours). A fugitive leak is under way when the
    # drone arrives; the paper does not say how long. 600 steps (60 s) carry the puffs 90-180 m at the
    # 1.5-3 m/s wind, across the search rectangle. With 0 (the leak starts with the flight) the plume had
    # not reached the sweep's path when the drone passed, and 7 of 100 Stage 2 episodes never detected it
    # within T_s; with 600 those seven detect it and succeed (MLE+EMGR, same scenes).
    plume_warmup_steps: int = 600
    # --- vehicle and atmosphere ---
    vehicle: str = "kinematic"                 # "kinematic" (paper Eq. dynamics) or "quadrotor" (ours)
    stability_class: str = "D"                 # Pasquill-Gifford class (paper V-A)

    def __post_init__(self):
        check_vector("source_region", self.source_region, 2)
        for i, v in enumerate(self.source_region):
            check_positive(f"source_region[{i}]", v)
        _check_interval("source_height", self.source_height, 0.0)
        check_range("drift_theta", self.drift_theta, 0.0)
        check_range("drift_sigma", self.drift_sigma, 0.0)
        check_vector("obstacle_count", self.obstacle_count, 2)
        check_int("obstacle_count[0]", self.obstacle_count[0], 0, 64)
        check_int("obstacle_count[1]", self.obstacle_count[1], self.obstacle_count[0], 64)
        _check_interval("obstacle_radius", self.obstacle_radius, 0.0)
        check_positive("obstacle_radius[0]", self.obstacle_radius[0])
        _check_interval("obstacle_height", self.obstacle_height, 0.0)
        check_range("source_clearance", self.source_clearance, 0.0)
        check_range("spawn_source_distance", self.spawn_source_distance, 0.0)
        check_range("spawn_obstacle_clearance", self.spawn_obstacle_clearance, 0.0)
        _check_interval("flight_band", self.flight_band, 0.0)
        _check_interval("spawn_height", self.spawn_height, self.flight_band[0], self.flight_band[1])
        check_range("spawn_margin", self.spawn_margin, 0.0)
        check_int("max_tries", self.max_tries, 1, 10**7)
        check_int("search_steps", self.search_steps, 0, 10**7)
        check_int("tracking_steps", self.tracking_steps, 0, 10**7)
        if self.search_steps + self.tracking_steps < 1:
            raise ConfigError(f"search_steps + tracking_steps = {self.search_steps + self.tracking_steps} "
                              f"must be >= 1 (an episode needs at least one control step)")
        check_positive("control_dt", self.control_dt)
        check_positive("d_conv", self.d_conv)
        check_positive("v_max", self.v_max)
        check_positive("drone_radius", self.drone_radius)
        if self.drone_radius >= self.flight_band[0]:
            raise ConfigError(f"drone_radius = {self.drone_radius!r} must be below flight_band[0] = "
                              f"{self.flight_band[0]!r}, or every spawn would touch the ground")
        check_positive("wind_scale", self.wind_scale)
        check_int("plume_warmup_steps", self.plume_warmup_steps, 0, 10**6)
        check_choice("vehicle", self.vehicle, VEHICLE_KINDS)
        check_choice("stability_class", self.stability_class, STABILITY_CLASSES)

    # --- derived quantities ---
    @property
    def episode_steps(self) -> int:
        """T_s + T_max control steps: the time limit of an episode (paper IV-F, Alg. 1)."""
        return self.search_steps + self.tracking_steps

    @property
    def time_limit(self) -> float:
        """(T_s + T_max) dt [s]."""
        return self.episode_steps * self.control_dt

    def replace(self, **changes) -> "TaskConfig":
        """A copy with some fields changed (validated again)."""
        return dataclasses.replace(self, **changes)

    def plume_config(self, base: PlumeConfig | None = None) -> PlumeConfig:
        """The PlumeConfig of this stage: `base` with this stage's drift, class and control step."""
        base = base or PlumeConfig()
        return dataclasses.replace(base, source_drift=self.source_drift, drift_theta=self.drift_theta,
                                   drift_sigma=self.drift_sigma, stability_class=self.stability_class,
                                   control_dt=self.control_dt)

    def vehicle_config(self, plume_cfg: PlumeConfig, **changes) -> VehicleConfig:
        """The VehicleConfig of this stage: its kind, v_max, control step, the domain and the flight band."""
        return VehicleConfig(kind=self.vehicle, v_max=self.v_max, dt=self.control_dt,
                             domain=tuple(plume_cfg.domain), z_min=self.flight_band[0],
                             z_max=self.flight_band[1], **changes)

    def check_domain(self, plume_cfg: PlumeConfig) -> None:
        """The stage's regions must fit the plume's domain."""
        lx, ly, lz = plume_cfg.domain
        for i, (v, L) in enumerate(zip(self.source_region, (lx, ly))):
            check_range(f"source_region[{i}]", v, 0.0, L, lo_open=True)
        check_range("source_height[1]", self.source_height[1], 0.0, lz)
        check_range("flight_band[1]", self.flight_band[1], 0.0, lz)
        if self.obstacle_count[1] > plume_cfg.max_obstacles:
            raise ConfigError(f"obstacle_count[1] = {self.obstacle_count[1]!r} exceeds the plume's "
                              f"max_obstacles = {plume_cfg.max_obstacles!r}")
        if 2 * self.spawn_margin >= min(lx, ly):
            raise ConfigError(f"spawn_margin = {self.spawn_margin!r} leaves no room in the domain {lx} x {ly} m")


# Curriculum of paper IV-D / V-A. Stage 2 and 3 spawn the source in a centred 226 x 98 m region.
STAGES = {
    "stage1": TaskConfig(name="stage1", source_region=(80.0, 40.0)),
    "stage2": TaskConfig(name="stage2", source_region=(226.0, 98.0)),
    "stage3": TaskConfig(name="stage3", source_region=(226.0, 98.0), source_drift=True,
                         drift_theta=0.03, drift_sigma=0.4),
}


def stage_config(name: str, **changes) -> TaskConfig:
    """The preset `name` (stage1..stage3) with some fields changed."""
    if name not in STAGES:
        raise ConfigError(f"stage = {name!r} is not one of {sorted(STAGES)}")
    return STAGES[name].replace(**changes) if changes else STAGES[name]
