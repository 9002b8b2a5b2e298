"""Onboard estimators of Sec. III-A, batched over worlds (leading axis W), numpy on the CPU.

forward: the continuous-release plume model C(r; theta) every estimator predicts with;
fractional: Grünwald-Letnikov wind filter, Eq. (gl_weights); mle: Eq. (proj_mle), coarse-to-fine;
particle_filter: Eq. (pf_update); kl: Eqs. (softmax_kl, kl_mismatch).
"""
from .forward import ForwardModel, source_bounds
from .fractional import FractionalWindFilter, gl_weights
from .kl import kl_mismatch, min_max, window_mismatch
from .mle import MLE, projected_correlation
from .particle_filter import ParticleFilter, systematic_resample

__all__ = ["ForwardModel", "source_bounds", "FractionalWindFilter", "gl_weights", "kl_mismatch",
           "min_max", "window_mismatch", "MLE", "projected_correlation", "ParticleFilter",
           "systematic_resample"]
