"""Every constant of gsl-mujoco, as frozen dataclasses with units and sources.

One module per stage of the data flow (plume, vehicle, autonomy, safety, task, agent); this package
re-exports them all, so ``from gsl_mujoco.config import PlumeConfig`` works for each.
"""
from ._validate import ConfigError
from .plume import (EDDY_DIFFUSIVITY, SHEAR_EXPONENT, STABILITY_CLASSES, PlumeConfig, SensorConfig,
                    check_obstacles)
from .vehicle import *  # noqa: F401,F403  (each module lists its dataclasses in __all__)
from .estimation import *  # noqa: F401,F403
from .planning import *  # noqa: F401,F403
from .safety import *  # noqa: F401,F403
from .task import *  # noqa: F401,F403
from .agent import *  # noqa: F401,F403
