"""The plume world (paper Sec. II): stable-fluids wind, Lagrangian Gaussian puffs, and their coupling."""
from .puffs import PuffSet, column_density, concentration
from .uniform import UniformWind

__all__ = ["PuffSet", "UniformWind", "column_density", "concentration"]
