"""Constants of the estimators (paper III-A): MLE, fractional wind filter, particle filter, KL detector.

Each default names its source: paper, sim (authors' simulator) or ours (with the reason).
"""
from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

from ._validate import check_choice, check_int, check_positive, check_range, check_vector

__all__: list = ["SOURCE_Z_MAX", "ALPHA_FILE", "ForwardConfig", "MLEConfig", "ParticleFilterConfig",
                 "KLConfig", "stored_alpha"]

SOURCE_Z_MAX = 12.0   # upper bound of the source height [m] (sim: sources spawn at z in [0, 12])
ALPHA_FILE = Path(__file__).resolve().parent.parent / "estimation" / "alpha.json"
ALPHA_FALLBACK = -0.5  # GL order when alpha.json is absent (ours: middle of the paper's [-0.9, 0])


def stored_alpha(path: Path = ALPHA_FILE) -> tuple:
    """(alpha, where it came from): the order chosen by ``gsl tune-alpha`` (its JSON file), else the fallback."""
    try:
        alpha = float(json.loads(Path(path).read_text())["alpha"])
    except (OSError, KeyError, ValueError, TypeError):
        return ALPHA_FALLBACK, "fallback (no readable alpha.json)"
    return alpha, f"{Path(path).name} (gsl tune-alpha)"


@dataclass(frozen=True)
class ForwardConfig:
    """The continuous-release forward model C(r; theta) used by every estimator (Sec. II-B in the mean)."""

    # Wind speeds below this are raised to it (direction kept; a zero wind blows along +x): a steady
    # plume needs advection, and the along-wind Gaussian integral divides by the speed (ours).
    min_wind_speed: float = 0.2          # [m/s]
    # Oldest puff age integrated over; None: the puff world's ring buffer, puff_capacity * tau_e
    # = 1024 * 0.2 s = 204.8 s (sim), since older puffs no longer exist there.
    max_age: float | None = None         # [s]
    # Implementation (estimation/forward.py): "numpy" (the reference, on the host: the README's
    # tables, and the faster choice on a CPU) or "warp" (for GPU rollouts: Warp kernels on the
    # mission's device, and there too the MLE's whole search, the particle filter with its W1 shift,
    # the wind filter and the EMGR planner, as kernels and torch work; its own random streams). Ours.
    backend: str = "numpy"

    def __post_init__(self):
        check_positive("min_wind_speed", self.min_wind_speed)
        check_choice("backend", self.backend, ("numpy", "warp"))
        if self.max_age is not None:
            check_positive("max_age", self.max_age)


@dataclass(frozen=True)
class MLEConfig:
    """Eq. (proj_mle) over a sliding window and its coarse-to-fine grid search; Eq. (gl_weights) filter."""

    # Sliding window of N measurements (ours; the paper gives no N): 200 samples = 20 s at 10 Hz.
    # Replaying 24 recorded survey flights of `gsl tune-alpha` (seed 1) through the MLE, the mean
    # localisation error was 27.4 / 21.1 / 19.2 m for N = 100 / 200 / 400 (eps_mle = 1e-10); 200
    # halves the cost of 400 per estimate.
    window: int = 200
    # eps_mle of Eq. (proj_mle) [(kg/m^3)^2] (ours, tuned on the replay above): hypotheses whose
    # predicted centred signal energy along the path is small against eps_mle are discounted instead
    # of winning by the score's invariance to the scale of a; this guards against the mean-plume
    # model's mismatch with the intermittent puffs. Same replay, N = 200: mean error 20.6 / 19.4 /
    # 17.8 / 15.7 / 15.1 / 16.7 m for eps_mle = 1e-9 / 1e-8 / 1e-7 / 1e-6 / 4e-6 / 2e-5 (larger
    # values pull the estimate toward the path). For scale: N sigma_e^2 = 2e-6. On exact synthetic
    # data a small eps_mle is best (tests/test_mle.py).
    eps_mle: float = 4e-6
    # Keep the fitted scale of a(theta) non-negative: anti-correlated hypotheses score 0 (ours: the
    # projected correlation is the MLE of Y = beta a + c with free beta; an emission rate beta < 0
    # is unphysical, and Eq. (proj_mle)'s square would otherwise reward anti-correlation).
    nonnegative: bool = True
    # Detections (y - b > 3 sigma_e) the window must hold before an estimate is valid (ours: three
    # detections constrain the three coordinates at the least).
    min_detections: int = 5
    # Coarse grid over the source bounds, cell centres (ours: 8 m x 8 m x 3 m cells on the 256 x 128
    # x 12 m prior, finer than the ~10-20 m width of the plume a few tens of metres downwind).
    coarse: tuple = (32, 16, 4)
    # Refinement: `refine_levels` levels, each a 3x3x3 stencil at half the previous spacing around the
    # `refine_top` best hypotheses so far (ours). Final (fine) spacing = coarse cell / 2**levels
    # = 1 m x 1 m x 0.375 m with the defaults.
    refine_levels: int = 3
    refine_top: int = 3
    # Then hill-climb on the fine lattice, 3x3x3 moves until the centre is best (ours: the objective
    # is narrow near the source, so a stencil can pick the wrong neighbour at a coarse level).
    polish_steps: int = 8
    # Search again only once this many new samples entered the window (ours: the estimate moves little
    # in 0.5 s, while a search of the 200-sample window costs ~12 ms; the first valid estimate is
    # searched at once). 1 searches at every new sample.
    refresh_every: int = 5
    # Grünwald-Letnikov order alpha of Eq. (gl_weights), in [-0.9, 0] (paper); the default is the one
    # stored by `gsl tune-alpha` in gsl_mujoco/estimation/alpha.json (see stored_alpha()).
    alpha: float = field(default_factory=lambda: stored_alpha()[0])
    # Wind history length of the filter [control steps] (ours: 300 steps = 30 s, the travel time of a
    # puff over ~45 m at the 1.5 m/s mean wind).
    wind_history: int = 300

    def __post_init__(self):
        check_int("window", self.window, 3, 100000)
        check_positive("eps_mle", self.eps_mle)
        check_choice("nonnegative", self.nonnegative, (True, False))
        check_int("min_detections", self.min_detections, 1, self.window)
        check_vector("coarse", self.coarse, 3)
        for i, n in enumerate(self.coarse):
            check_int(f"coarse[{i}]", n, 1, 1000)
        check_int("refine_levels", self.refine_levels, 0, 10)
        check_int("refine_top", self.refine_top, 1, 1000)
        check_int("polish_steps", self.polish_steps, 0, 1000)
        check_int("refresh_every", self.refresh_every, 1, 100000)
        check_range("alpha", self.alpha, -0.9, 0.0)
        check_int("wind_history", self.wind_history, 1, 100000)


@dataclass(frozen=True)
class ParticleFilterConfig:
    """Eq. (pf_update), ESS-triggered systematic resampling with jitter (paper III-A)."""

    particles: int = 2000                # N_p (ours: ~1 particle per 200 m^3 of the 256x128x12 m prior)
    ess_threshold: float = 0.5           # resample when ESS < threshold * N_p (ours: the usual N_p/2)
    # Model error added to sigma_e in quadrature (ours), so the likelihood of Eq. (pf_update) uses
    # sigma^2 = sigma_e^2 + model_error_abs^2 + (model_error_rel * C(r; theta))^2 (per particle):
    # the absolute part keeps the weights from collapsing on the mean-plume model's error, the
    # relative part allows for the meander of the instantaneous plume. Replaying 24 recorded survey
    # flights (seed 1), mean / final-median error of the PF mean: rel 0, abs 1e-4: 12.6 / 4.7 m;
    # rel 0.1, abs 1e-4: 12.9 / 4.8 m; rel 0.1, abs 2e-4: 14.4 / 5.4 m; rel 0.5, abs 2e-4:
    # 18.8 / 8.1 m; rel 1: ~30 / ~19 m (a large relative part makes over-predicting hypotheses cheap).
    model_error_abs: float = 1e-4        # [kg/m^3]
    model_error_rel: float = 0.1         # [-]
    # Jitter after resampling: per axis std = max(jitter_min, jitter_scale * weighted particle std)
    # (ours: a shrunk kernel as in regularised PFs, with a floor so the cloud never freezes).
    jitter_scale: float = 0.1            # [-]
    jitter_min: float = 0.25             # [m]
    # Fading memory (ours): before each update ln w <- forgetting * ln w, so old measurements count
    # with weight forgetting^age; 0.995 keeps 1 / (1 - 0.995) = 200 samples, the MLE's window. Without
    # it a filter that has collapsed on a wrong mode of the meandering plume never leaves it
    # (stage 2, 8 seeded episodes: PF errors of 40-97 m for 1500 steps while the MLE's were 7-18 m).
    forgetting: float = 0.995            # [-], 1 = the plain Bayes update of Eq. (pf_update)
    # Defensive particles (ours): at each resampling prior_fraction of the particles are redrawn from
    # the uniform prior and, when the update is given an anchor (the onboard stack passes the MLE,
    # the "competing yet complementary" estimate of III-A-2), anchor_fraction are drawn around it with
    # std anchor_std per axis. Together they carry only prior_mass of the weight, so they barely move
    # the estimate (nor the W1 reward) but let the filter find a mode it has lost. Their cost: a prior draw is
    # never charged for the detections before its resampling, so in a void (non-detections where the mean
    # plume predicts gas) it outweighs the particles at the source within a few steps and the estimate jumps
    # 40-90 m (synthetic survey then void, 1200 steps; 7-12 m without them). SupervisorConfig.pf_fusion.
    prior_fraction: float = 0.05         # [-]
    anchor_fraction: float = 0.05        # [-]
    anchor_std: float = 3.0              # [m] (ours: below d_conv = 5 m)
    prior_mass: float = 1e-3             # [-]
    # Bins over the bounds for ParticleFilter.spatial_entropy (ours: the MLE's coarse cells).
    entropy_bins: tuple = (32, 16, 4)

    def __post_init__(self):
        check_int("particles", self.particles, 2, 10_000_000)
        check_range("ess_threshold", self.ess_threshold, 0.0, 1.0)
        check_range("model_error_abs", self.model_error_abs, 0.0)
        check_range("model_error_rel", self.model_error_rel, 0.0)
        check_range("jitter_scale", self.jitter_scale, 0.0)
        check_range("jitter_min", self.jitter_min, 0.0)
        check_range("forgetting", self.forgetting, 0.0, 1.0, lo_open=True)
        check_range("prior_fraction", self.prior_fraction, 0.0, 1.0, hi_open=True)
        check_range("anchor_fraction", self.anchor_fraction, 0.0, 1.0 - self.prior_fraction, hi_open=True)
        check_range("anchor_std", self.anchor_std, 0.0)
        check_range("prior_mass", self.prior_mass, 0.0, 1.0, hi_open=True)
        check_vector("entropy_bins", self.entropy_bins, 3)
        for i, n in enumerate(self.entropy_bins):
            check_int(f"entropy_bins[{i}]", n, 1, 1000)


@dataclass(frozen=True)
class KLConfig:
    """Eqs. (softmax_kl, kl_mismatch): the model-mismatch detector."""

    buffer: int = 50                     # N_b measurements (ours: 5 s at 10 Hz)
    tau: float = 0.2                     # softmax temperature (ours: min-max values span 1/tau = 5 nats)

    def __post_init__(self):
        check_int("buffer", self.buffer, 2, 100000)
        check_positive("tau", self.tau)
