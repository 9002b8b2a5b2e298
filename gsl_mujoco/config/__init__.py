"""Every constant of gsl-mujoco, as frozen dataclasses with units and sources.

One module per stage of the data flow (plume, vehicle, autonomy, safety, task, agent); this package
re-exports them all, so ``from gsl_mujoco.config import PlumeConfig`` works for each.
"""
from ._validate import ConfigError
from .plume import (EDDY_DIFFUSIVITY, SHEAR_EXPONENT, STABILITY_CLASSES, PlumeConfig, SensorConfig,
                    check_obstacles)
