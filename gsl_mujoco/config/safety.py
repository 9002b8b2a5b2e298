"""Constants of the robust control barrier function QP (paper IV-E, Eq. rcbf_qp).

Each default names its source: paper, sim (authors' simulator) or ours (with the reason).
"""
from __future__ import annotations

from dataclasses import dataclass

from ._validate import ConfigError, check_choice, check_int, check_positive, check_range, check_vector

__all__: list = ["RCBFConfig", "RCBF_BACKENDS"]

RCBF_BACKENDS = ("serial", "parallel")


@dataclass(frozen=True)
class RCBFConfig:
    """The safety filter of Eq. (rcbf_qp): barriers, QP weights, speed box and ProxSuite settings.

    Speeds in m/s, lengths in m, rates in 1/s.
    """

    # --- Eq. (rcbf_qp) ---
    # Class-K rate (ours). For the kinematic step r+ = r + dt (u + d) and a convex barrier (sphere
    # distance, planes) the constraint gives h_eff+ >= (1 - gamma_b dt) h_eff, so any gamma_b dt <= 1
    # keeps h_eff >= 0; 2 1/s (gamma_b dt = 0.2) brakes from v_max over the last ~4 m of margin,
    # gentle enough for a velocity-tracking quadrotor with lag.
    gamma_b: float = 2.0
    d_max: float = 0.05              # worst-case disturbance bound |d_k| [m/s] (sim)
    slack_weight: float = 1e4        # M of Eq. (rcbf_qp) (paper: M >> 1; ours 1e4: far above any multiplier)
    # Keep-out margin delta_s around obstacles [m] (ours; Table II's smallest min h is 2.54 m).
    delta_s: float = 2.5
    # Margin inside the flight band / lateral walls [m] (ours: the band [z_min, z_max] is itself
    # the allowed set; 0.5 m leaves room for a lagging vehicle).
    band_margin: float = 0.5
    dt: float = 0.1                  # control step [s] (paper V-A); only for the check gamma_b dt <= 1

    # --- barriers ---
    z_min: float = 4.0               # floor of the flight band [m] (paper V-A)
    z_max: float = 60.0              # ceiling of the flight band [m] (paper V-A)
    # Lateral domain walls x in [0, L_x], y in [0, L_y] as barriers (ours: off; the paper's RCBF has
    # obstacles only and Eq. (dynamics) projects onto Omega, which is no collision).
    lateral_walls: bool = False
    domain_xy: tuple = (256.0, 128.0)  # L_x, L_y [m] (paper V-A), used when lateral_walls
    max_obstacles: int = 8           # obstacle slots per world (ours: PlumeConfig.max_obstacles)

    # --- speed limit ---
    v_max: float = 8.0               # |u_safe|_inf <= v_max [m/s] (paper V-A)
    # Enforce the speed limit as hard box rows; when the box and the barriers cannot hold together
    # (the box-limited solve needs slack) the box is dropped and the QP is solved again: safety has
    # priority over the speed bound (ours).
    speed_box: bool = True

    # --- solver ---
    # 'serial': one PrimalDualLDLT QP per world solved in a loop; 'parallel': proxsuite's
    # solve_in_parallel over a BatchQP (ProxSuite picks PrimalLDLT there, ~2x the iterations).
    # Serial is faster on the 2-core CPU at W = 1..256 (ours, measured: gsl bench rcbf).
    backend: str = "serial"
    num_threads: int = 0             # OpenMP threads for 'parallel'; 0: all (ours)
    warm_start: bool = True          # start each world's QP from its previous result (paper: warm-started)
    # ProxSuite's inequality penalty mu_in that a warm-started solve restarts from (ours, measured:
    # keeping the previous solve's final mu_in, ~1e-8, needs up to ~1500 iterations when the active
    # set changes; 1e-4 gives a median 3 and at most ~20 iterations, 1e-1 (cold default) about 13).
    warm_mu_in: float = 1e-4
    eps_abs: float = 1e-9            # ProxSuite absolute tolerance (ours: well below any physical scale)
    max_iter: int = 1000             # ProxSuite iteration limit (ours)
    active_tol: float = 1e-6         # |u_S| above this counts as an active correction [m/s] (ours)
    slack_tol: float = 1e-6          # eps_s above this counts as relaxed [m/s] (ours)

    def __post_init__(self):
        check_positive("gamma_b", self.gamma_b)
        check_positive("dt", self.dt)
        if self.gamma_b * self.dt > 1.0:
            raise ConfigError(f"gamma_b = {self.gamma_b!r} with dt = {self.dt!r} gives gamma_b*dt = "
                              f"{self.gamma_b * self.dt:g} > 1: a step could cross the barrier "
                              f"(the discrete-time condition needs gamma_b*dt <= 1)")
        check_range("d_max", self.d_max, 0.0)
        check_range("slack_weight", self.slack_weight, 1.0, lo_open=True)
        check_range("delta_s", self.delta_s, 0.0)
        check_range("band_margin", self.band_margin, 0.0)
        check_range("z_min", self.z_min)
        check_range("z_max", self.z_max, self.z_min + 2 * self.band_margin, lo_open=True)
        check_vector("domain_xy", self.domain_xy, 2)
        for i, v in enumerate(self.domain_xy):
            check_range(f"domain_xy[{i}]", v, 2 * self.band_margin, lo_open=True)
        check_int("max_obstacles", self.max_obstacles, 0, 64)
        check_positive("v_max", self.v_max)
        check_choice("backend", self.backend, RCBF_BACKENDS)
        check_int("num_threads", self.num_threads, 0, 1024)
        check_range("warm_mu_in", self.warm_mu_in, 0.0, 1.0, lo_open=True)
        check_positive("eps_abs", self.eps_abs)
        check_int("max_iter", self.max_iter, 1)
        check_positive("active_tol", self.active_tol)
        check_positive("slack_tol", self.slack_tol)
        for name in ("lateral_walls", "speed_box", "warm_start"):
            check_choice(name, getattr(self, name), (True, False))
