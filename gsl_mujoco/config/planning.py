"""Constants of the EMGR Gramians and planner (III-B), Phase 0 search, meta-supervisor (IV-B), 15-D state (IV-A-1).

Each default names its source: paper, sim (authors' simulator) or ours (with the reason).

Plume scales used in the reasons below (class D, PlumeConfig defaults): puffs start at sigma_0 = 2 m and
grow as sigma^2 = 4 + 2 K_D a, so a plume 30 m downwind of the source (age 20 s at 1.5 m/s) has
sigma_y ~ 12.5 m, sigma_z ~ 7.5 m and a centreline concentration ~ 6e-3 kg/m^3, 100 m downwind
sigma_y ~ 23 m and ~ 2e-3 kg/m^3 (noise sigma_e = 1e-4). Puffs rise a_b / c_b = 22.75 m above the
source (z_src in [0, 12] m, sim). One control step at v_max moves the drone v_max dt = 0.8 m;
success is d_conv = 5 m (paper).
"""
from __future__ import annotations

from dataclasses import dataclass

from ._validate import check_choice, check_int, check_positive, check_range

__all__ = ["EMGRConfig", "SearchConfig", "SupervisorConfig", "StateConfig"]


@dataclass(frozen=True)
class EMGRConfig:
    """Empirical observability Gramian, Eqs. (emgr_phi, W_accum), and the planner of Eq. (planner_phi)."""

    # Perturbation of theta in Eq. (emgr_phi) [m]. ours: a quarter of the narrowest puff (sigma_0 = 2 m), so the
    # central difference error of a Gaussian, ~(eps/sigma)^2 / 2, stays below 4 %; well above float64 round-off.
    eps: float = 0.5
    # Perturbation of the sensor position in Eq. (planner_phi) [m]. ours: same reason as eps.
    plan_eps: float = 0.5
    # Forgetting factor of Eq. (W_accum). ours: memory 1/(1-gamma) = 100 steps = 10 s, in which the drone flies
    # 80 m (a plume width) and puffs move 15 m: older information was gathered about a different theta_hat.
    gamma_w: float = 0.99
    # eps_W of the inverse trace [(kg/m^3/m)^2], also the floor on sigma_min. ours: (sigma_e / 100 m)^2, the
    # information of a gradient one noise level over 100 m; real plume Gramians hold 1e-9 .. 1e-5.
    eps_w: float = 1e-12
    v_max: float = 8.0            # speed bound [m/s] (paper V-A)
    dt: float = 0.1               # control step [s] (paper V-A)
    # Candidates lie lookahead * v_max * dt from the drone. ours: 5 steps = 4 m, below d_conv = 5 m (so the
    # planner can settle inside the success radius) and about 2 sigma_0, so candidates see different gradients.
    lookahead: int = 5
    # Candidate directions: n_azimuth per ring on rings at 0 and +-elevation_deg, plus straight up and down
    # (26 directions for 8 and 45 deg: the neighbours of a 3x3x3 cube). ours: covers the sphere at 45 deg.
    n_azimuth: int = 8
    elevation_deg: float = 45.0

    def __post_init__(self):
        check_positive("eps", self.eps)
        check_positive("plan_eps", self.plan_eps)
        check_range("gamma_w", self.gamma_w, 0.0, 1.0)
        check_positive("eps_w", self.eps_w)
        check_positive("v_max", self.v_max)
        check_positive("dt", self.dt)
        check_int("lookahead", self.lookahead, 1, 1000)
        check_int("n_azimuth", self.n_azimuth, 3, 360)
        check_range("elevation_deg", self.elevation_deg, 0.0, 90.0, lo_open=True, hi_open=True)

    @property
    def step_radius(self) -> float:
        """Distance of the candidates from the drone [m]."""
        return self.lookahead * self.v_max * self.dt

    @property
    def n_candidates(self) -> int:
        return 3 * self.n_azimuth + 2


@dataclass(frozen=True)
class SearchConfig:
    """Phase 0 search (Sec. IV-B, Algorithm 1): a perimeter sweep, then wind-biased Levy flights."""

    v_max: float = 8.0            # flight speed [m/s] (paper V-A)
    dt: float = 0.1               # control step [s] (paper V-A)
    # Search altitude [m]. ours: source height (0..12 m, sim) plus the buoyant rise a_b/c_b = 22.75 m puts the
    # plume centreline at 23..35 m once risen (95 % of the rise within 15 s); 28 m is the middle, and the
    # plume is sigma_z ~ 7..13 m thick there.
    altitude: float = 28.0
    # Inset of the sweep rectangle from the domain walls [m]; Levy flights stay inside it too. ours: the Stage 2
    # source region (226 x 98 m, centred) leaves 15 m to each wall, so every source lies inside the rectangle
    # and its plume must cross the rectangle on its way out of the domain.
    inset: float = 15.0
    perimeter_sweep: bool = True  # fly the sweep before the Levy flights (paper); False: Levy only (ablations)
    # Levy exponent mu of p(l) ~ l^-mu on [levy_min, levy_max]. ours: mu = 2, the optimum for sparse,
    # revisitable targets (Viswanathan et al., Nature 1999).
    levy_mu: float = 2.0
    levy_min: float = 10.0        # shortest leg [m]. ours: about the plume half-width sigma_y 30 m downwind
    levy_max: float = 100.0       # longest leg [m]. ours: the rectangle's short side (98 m); longer legs end at walls
    # Headings: upwind +- zigzag_deg (alternating per leg, crosswind casting) plus von Mises noise of
    # concentration heading_kappa. ours: 45 deg keeps cos 45 = 0.71 of each leg upwind while sweeping
    # crosswind; kappa = 4 is a circular spread of ~30 deg.
    zigzag_deg: float = 45.0
    heading_kappa: float = 4.0
    # Below this horizontal wind [m/s] headings are uniform. ours: the OU gusts' stationary spread
    # (0.15/sqrt(2*0.02) = 0.75 m/s) dominates the direction of a measured wind this weak.
    calm_wind: float = 0.2
    max_redraws: int = 8          # headings tried before a leg heads for the rectangle centre (ours)
    # A leg (or sweep side) is abandoned after leg_timeout_factor * (its steps at v_max) + leg_timeout_slack
    # steps. ours: the RCBF detour around a 12 m obstacle adds < pi * 12 = 38 m (48 steps) to a leg.
    leg_timeout_factor: float = 2.0
    leg_timeout_slack: int = 50

    def __post_init__(self):
        check_positive("v_max", self.v_max)
        check_positive("dt", self.dt)
        check_positive("altitude", self.altitude)
        check_range("inset", self.inset, 0.0)
        check_range("levy_mu", self.levy_mu, 1.0, 3.0, lo_open=True)
        check_positive("levy_min", self.levy_min)
        check_range("levy_max", self.levy_max, self.levy_min, None, lo_open=True)
        check_range("zigzag_deg", self.zigzag_deg, 0.0, 90.0)
        check_range("heading_kappa", self.heading_kappa, 0.0)
        check_range("calm_wind", self.calm_wind, 0.0)
        check_int("max_redraws", self.max_redraws, 1, 1000)
        check_range("leg_timeout_factor", self.leg_timeout_factor, 1.0)
        check_int("leg_timeout_slack", self.leg_timeout_slack, 0, 100000)


@dataclass(frozen=True)
class SupervisorConfig:
    """Meta-supervisor, Eqs. (fusion, fusion_weight, w_kl, w_prox, w_void, w_action, blend) and the stagnation
    override (Sec. IV-B).

    KL constants assume the detector's defaults (KLConfig: tau = 0.2, N_b = 50), at which two min-max normalised
    buffers differing by 10 % noise give D_KL ~ 0.1 nat, independent uniform buffers ~ 1.6 nat, and sparse
    buffers with mismatched peaks ~ 3.7 nat, below the bound ~ 1/tau = 5 nat (measured, medians of 500 draws).
    Scale kappa_kl by tau / 0.2 (and b_kl alike) if tau changes.
    """

    # Midpoint of the fusion sigmoid [m]. ours: = d_conv; closer estimates agree. Measured alternatives
    # (bench/results/fusion_h200/, H200, 100 episodes per row on the same scenes): the PF's posterior spreads
    # 5-50 m, so at 5 m theta_hat is the PF mean in nearly every tracking step; MLE+EMGR+PF+KL reached
    # 84 / 89 / 93 % of Stage 1 and 84 / 87 / 86 % of Stage 2 episodes at d_sigma = 5 / 15 / 30 m, but the
    # shipped policies (trained at 5 m) gave 89 / 77 / 71 % (Stages 1-3) at 30 m instead of 88 / 80 / 79 %,
    # and a curriculum retrained at 30 m did no better (bench/results/cur30_cpu/).
    d_sigma: float = 5.0
    # Which tracking steps fuse the PF, Eq. (fusion)'s "when the particle filter is active" (ours):
    # "phase1": every Phase 1 step; "mle_valid": only while the MLE window holds min_detections
    # detections. Once the plume is lost the PF, fed only non-detections, drifts away from wherever the
    # drone looked (and the drone chases it); with "mle_valid" theta_hat then holds the last valid MLE.
    # Measured (bench/results/gate_h200/, H200, 100 episodes per row, the README's scenes): MLE+EMGR+PF+KL on
    # Stage 1 84 % (phase1, 5 m), 89 % (mle_valid, 5 m), 98 % (mle_valid, d_sigma 30 m; Stage 2 86 %), the
    # planner's command through the SAC stack 97 %; the shipped policies (trained with phase1 at 5 m) give
    # 92 / 76 / 71 % with mle_valid at 30 m against 88 / 80 / 79 % as trained, so the default stays phase1.
    pf_fusion: str = "phase1"
    sigma_scale: float = 1.0      # sigmoid argument is (d - d_sigma) / sigma_scale [m] (paper: unit logistic in m)
    # Eq. (w_kl): onset at D_KL = b_kl / kappa_kl = 0.25 nat (above the 0.1 nat of a noisy but correct model);
    # independent buffers (1.6 nat) give omega_kl = 0.80, mismatched peaks (3.7 nat) 0.98. ours.
    kappa_kl: float = 1.2         # [1/nat]
    b_kl: float = 0.3
    # Eq. (w_prox): full authority within d_0, none beyond d_1 [m]. ours: d_0 = d_conv; d_1 = 25 m ~ 2 sigma_y of
    # the plume 30 m downwind, the width of the Gramian-bias basin around theta_hat.
    d_0: float = 5.0
    d_1: float = 25.0
    # Eq. (w_void) onset / saturation [steps without detection]. ours: n_0 = 20 (2 s, longer than crossing a
    # plume half-width 12.5 m at v_max, so intermittent gaps inside the plume do not count); n_1 = 100 (10 s,
    # 80 m flown: beyond any plume width, the plume is lost).
    n_0: int = 20
    n_1: int = 100
    omega_fl: float = 0.1         # exploration floor of Eq. (w_action). ours: keeps 10 % RL authority always
    c_p: float = 0.5              # proximity scale of Eq. (w_action). ours: half authority near theta_hat
    # Stagnation: the displacement over a window of n_stag steps, |r_k - r_{k-n_stag}|, below delta_stag [m]
    # sets omega_act = 1 for n_esc steps. ours: a window (not the single step) also catches dithering between
    # candidates; delta_stag = sigma_0 = 2 m, the smallest plume scale (less motion samples the same puffs);
    # n_stag = 20 (2 s, 16 m at v_max); n_esc = 32 >= d_1 / (v_max dt), long enough to leave the basin.
    delta_stag: float = 2.0
    n_stag: int = 20
    n_esc: int = 32

    def __post_init__(self):
        check_range("d_sigma", self.d_sigma, 0.0)
        check_positive("sigma_scale", self.sigma_scale)
        check_choice("pf_fusion", self.pf_fusion, ("phase1", "mle_valid"))
        check_range("kappa_kl", self.kappa_kl, 0.0)
        check_range("b_kl", self.b_kl, 0.0)
        check_range("d_0", self.d_0, 0.0)
        check_range("d_1", self.d_1, self.d_0, None, lo_open=True)
        check_int("n_0", self.n_0, 0, 10**9)
        check_int("n_1", self.n_1, self.n_0 + 1, 10**9)
        check_range("omega_fl", self.omega_fl, 0.0, 1.0)
        check_range("c_p", self.c_p, 0.0, 1.0)
        check_range("delta_stag", self.delta_stag, 0.0)
        check_int("n_stag", self.n_stag, 1, 10**6)
        check_int("n_esc", self.n_esc, 0, 10**6)


@dataclass(frozen=True)
class StateConfig:
    """Normalisations of the 15-D state, Eqs. (state, emgr_hint) (Sec. IV-A-1)."""

    u_max_w: float = 5.0          # wind normalisation [m/s] (sim)
    v_max: float = 8.0            # planner speed normalisation [m/s] (paper V-A)
    # Deadzone of Eq. (emgr_hint) [nat]. ours: = b_kl / kappa_kl = 0.25 nat, above a noisy correct model (0.1 nat).
    delta_h: float = 0.25
    d_max: float = 5.0            # D_KL normalisation [nat]. ours: ~1/tau, the largest mismatch at tau = 0.2
    # Void-step normalisation [steps]. ours: 2 n_1, so the feature still tells "lost" from "long lost".
    n_max: int = 200
    # zeta_sc [1/(kg/m^3/m)^2]: zeta_tilde = 1/2 when tr W = 1/zeta_sc = 1e-6. ours: about the geometric middle
    # of tr W over a 100-step memory in the plume, ~5e-7 (100 m downwind) .. 1e-5 (30 m downwind).
    zeta_sc: float = 1e6

    def __post_init__(self):
        check_positive("u_max_w", self.u_max_w)
        check_positive("v_max", self.v_max)
        check_range("delta_h", self.delta_h, 0.0)
        check_positive("d_max", self.d_max)
        check_int("n_max", self.n_max, 1, 10**9)
        check_positive("zeta_sc", self.zeta_sc)
