"""The plume world (paper Sec. II): stable-fluids wind, Lagrangian Gaussian puffs, and their coupling."""
from .puffs import PuffSet, column_density, concentration
from .uniform import UniformWind
from .wind import WindField
from .world import PlumeWorld, SourceDrift

__all__ = ["PlumeWorld", "PuffSet", "SourceDrift", "UniformWind", "WindField", "column_density",
           "concentration"]
