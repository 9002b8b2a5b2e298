"""Constants of the plume world (paper Sec. II) and of the sensor (Sec. III-A, Sec. IV-B).

Every default names its source: "paper" (the PDF's text or tables), "sim" (read off the authors'
public simulator, see shared/reference/constants.md), or "ours" (chosen here, with the reason).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

from ._validate import (ConfigError, check_choice, check_int, check_positive, check_range,
                        check_vector)

STABILITY_CLASSES = ("A", "B", "C", "D", "E", "F", "G")

# Power-law shear exponent per Pasquill-Gifford class (sim; the paper gives 0.25 for class D).
SHEAR_EXPONENT = {"A": 0.10, "B": 0.15, "C": 0.20, "D": 0.25, "E": 0.30, "F": 0.35, "G": 0.40}

# Eddy diffusivity K_D (x, y, z) in m^2/s per class (sim). Langevin intensity ell = sqrt(2 K_D) (sim).
EDDY_DIFFUSIVITY = {
    "A": (4.3, 14.2, 11.9), "B": (3.0, 8.5, 5.5), "C": (2.2, 5.5, 2.8), "D": (1.5, 3.8, 1.3),
    "E": (1.0, 2.2, 0.6), "F": (0.5, 1.1, 0.15), "G": (0.25, 0.5, 0.07),
}


@dataclass(frozen=True)
class PlumeConfig:
    """Wind (Sec. II-A) and gas puffs (Sec. II-B). Lengths in m, times in s, masses in kg."""

    # --- domain and grid ---
    domain: tuple = (256.0, 128.0, 128.0)      # L_x, L_y, L_z [m] (paper V-A)
    grid: tuple = (64, 32, 32)                 # cells, dx = 4 m (sim)
    control_dt: float = 0.1                    # control step [s] (paper V-A)
    # Fluid steps per control step. The authors use 3 (dt = 1/30 s); stable fluids are unconditionally
    # stable and the advective CFL number at the 1.5 m/s mean wind is 1.5*0.1/4 = 0.04 even with one
    # step, so one step per control step is our default (ours; 3x cheaper, see README).
    fluid_substeps: int = 1
    # Backtrace of the semi-Lagrangian advection: 1 = Euler (Stam's), 2 = RK2 midpoint (ours: at the
    # CFL number 0.04 of one 0.1 s step the two backtraces differ by ~1 cm on 4 m cells, and Euler
    # saves a sixth of the fluid step: 9.9 vs 11.5 ms on the 2-core CPU).
    advection_order: int = 1
    sor_iterations: int = 25                   # red-black SOR sweeps per projection (sim)
    sor_omega: float = 1.7                     # over-relaxation factor (sim)
    viscosity: float = 0.0                     # kinematic viscosity nu [m^2/s]; 0 disables diffusion (ours)

    # --- mean wind and gusts (OU forcing) ---
    mean_wind_speed: float = 1.5               # [m/s] at the reference height (sim)
    wind_direction_deg: float | None = None    # None: uniform in [0, 360) per episode (sim)
    reference_height: float = 10.0             # z_ref of the power law [m] (ours: WMO 10 m standard)
    ou_kappa_uv: float = 0.02                  # OU mean reversion of horizontal gusts [1/s] (sim)
    ou_sigma_uv: float = 0.15                  # OU intensity of horizontal gusts [m/s/sqrt(s)] (sim)
    ou_kappa_w: float = 0.05                   # OU mean reversion of vertical gusts [1/s] (sim)
    ou_sigma_w: float = 0.05                   # OU intensity of vertical gusts [m/s/sqrt(s)] (sim)
    # Relaxation time of u toward the forced profile [s] (ours: with the sim's ground drag, 1.5 s keeps
    # the mean speed at z_ref = 10 m near the configured 1.5 m/s (measured 1.33 m/s; 5 s gave 0.81)
    # and the field's maximum at 3.7 m/s, the value of the paper's Fig. 2a; 1 s would give 1.47 m/s
    # but lets 7% of the free stream flow into obstacles between projections, 1.5 s less than 3%).
    forcing_timescale: float = 1.5
    stability_class: str = "D"                 # Pasquill-Gifford class (paper V-A)
    ground_drag_cells: int = 3                 # lowest cells with proportional drag (sim)
    ground_drag: float = 0.08                  # drag factor 1 - c (1 - k/n) per fluid step (sim)

    # --- gas release (Lagrangian puffs) ---
    emission_rate: float = 5.0                 # Q [kg/s] (sim)
    release_interval: float = 0.2              # tau_e [s] (sim)
    puff_capacity: int = 1024                  # ring buffer size (sim)
    sigma0: float = 2.0                        # initial puff size [m] (sim)
    release_jitter: float = 1.5                # std of the release position per axis [m] (sim)
    buoyancy: float = 4.55                     # a_b [m/s^2] for methane (paper II-B)
    buoyancy_decay: float = 0.2                # c_b [1/s] (sim)
    langevin: bool = True                      # sub-grid Langevin noise of Eq. (puff_update) (paper)

    # --- moving source (Stage 3) ---
    source_drift: bool = False                 # OU drift of the source (paper IV-D, V-A)
    drift_theta: float = 0.03                  # theta_OU [1/s] (paper V-A)
    drift_sigma: float = 0.4                   # sigma_OU [m/sqrt(s)] (paper V-A)

    max_obstacles: int = 8                     # obstacle slots per world (ours; the paper uses 3-5)

    def __post_init__(self):
        check_vector("domain", self.domain, 3)
        for i, v in enumerate(self.domain):
            check_positive(f"domain[{i}]", v)
        check_vector("grid", self.grid, 3)
        for i, n in enumerate(self.grid):
            check_int(f"grid[{i}]", n, 4, 1024)
        check_positive("control_dt", self.control_dt)
        check_int("fluid_substeps", self.fluid_substeps, 1, 100)
        check_choice("advection_order", self.advection_order, (1, 2))
        check_int("sor_iterations", self.sor_iterations, 0, 10000)
        check_range("sor_omega", self.sor_omega, 0.0, 2.0, lo_open=True, hi_open=True)
        check_range("viscosity", self.viscosity, 0.0)
        check_range("mean_wind_speed", self.mean_wind_speed, 0.0, 30.0)
        if self.wind_direction_deg is not None:
            check_range("wind_direction_deg", self.wind_direction_deg, 0.0, 360.0, hi_open=True)
        check_positive("reference_height", self.reference_height)
        for name in ("ou_kappa_uv", "ou_sigma_uv", "ou_kappa_w", "ou_sigma_w"):
            check_range(name, getattr(self, name), 0.0)
        check_positive("forcing_timescale", self.forcing_timescale)
        check_choice("stability_class", self.stability_class, STABILITY_CLASSES)
        check_int("ground_drag_cells", self.ground_drag_cells, 0, self.grid[2])
        check_range("ground_drag", self.ground_drag, 0.0, 1.0)
        check_positive("emission_rate", self.emission_rate)
        check_positive("release_interval", self.release_interval)
        check_int("puff_capacity", self.puff_capacity, 1, 1 << 20)
        check_positive("sigma0", self.sigma0)
        check_range("release_jitter", self.release_jitter, 0.0)
        check_range("buoyancy", self.buoyancy, 0.0)
        check_range("buoyancy_decay", self.buoyancy_decay, 0.0)
        check_range("drift_theta", self.drift_theta, 0.0)
        check_range("drift_sigma", self.drift_sigma, 0.0)
        check_int("max_obstacles", self.max_obstacles, 0, 64)

    # --- derived quantities ---
    @property
    def cell_size(self) -> tuple:
        """(dx, dy, dz) [m]."""
        return tuple(L / n for L, n in zip(self.domain, self.grid))

    @property
    def fluid_dt(self) -> float:
        return self.control_dt / self.fluid_substeps

    @property
    def shear_exponent(self) -> float:
        return SHEAR_EXPONENT[self.stability_class]

    @property
    def eddy_diffusivity(self) -> tuple:
        return EDDY_DIFFUSIVITY[self.stability_class]

    @property
    def langevin_intensity(self) -> tuple:
        """ell_alpha = sqrt(2 K_D,alpha) per axis (sim)."""
        return tuple(math.sqrt(2.0 * k) for k in self.eddy_diffusivity)

    @property
    def puff_mass(self) -> float:
        """m_i = Q tau_e (paper II-B)."""
        return self.emission_rate * self.release_interval

    def check_source(self, source, field_name: str = "source") -> None:
        """A source must lie inside the domain."""
        check_vector(field_name, source, 3)
        for i, (v, L) in enumerate(zip(source, self.domain)):
            check_range(f"{field_name}[{i}]", v, 0.0, L)


@dataclass(frozen=True)
class SensorConfig:
    """The onboard gas sensor, Eq. (observation_model) and the state features of Eq. (state)."""

    noise_std: float = 1e-4          # sigma_e [kg/m^3] (sim)
    bias: float = 1e-4               # b [kg/m^3] ambient bias (sim)
    detection_sigmas: float = 3.0    # detection when c_sig > 3 sigma_e (paper IV-B)
    kappa_c: float = 1e-4            # noise scale of the log compression [kg/m^3] (sim)
    c_ceil: float = 5e-3             # saturation ceiling of the log compression [kg/m^3] (sim)

    def __post_init__(self):
        check_range("noise_std", self.noise_std, 0.0)
        check_range("bias", self.bias, 0.0)
        check_positive("detection_sigmas", self.detection_sigmas)
        check_positive("kappa_c", self.kappa_c)
        check_positive("c_ceil", self.c_ceil)

    @property
    def detection_threshold(self) -> float:
        return self.detection_sigmas * self.noise_std


def check_obstacles(obstacles, domain, source=None, field_name: str = "obstacles") -> None:
    """Obstacles are rows (cx, cy, cz, radius); none may cover the source."""
    import numpy as np

    obs = np.asarray(obstacles, dtype=float).reshape(-1, 4)
    for i, (cx, cy, cz, r) in enumerate(obs):
        check_positive(f"{field_name}[{i}].radius", r)
        for j, (v, L) in enumerate(zip((cx, cy, cz), domain)):
            check_range(f"{field_name}[{i}].centre[{j}]", v, 0.0, L)
        if source is not None:
            d = math.dist((cx, cy, cz), tuple(source))
            if d <= r:
                raise ConfigError(f"{field_name}[{i}] = (centre {(cx, cy, cz)}, radius {r}) covers the "
                                  f"source at {tuple(source)} (distance {d:.2f} m <= radius); "
                                  f"the source must lie outside every obstacle")
