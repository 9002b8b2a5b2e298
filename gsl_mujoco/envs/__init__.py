"""Gymnasium environments of gsl-mujoco: ``gsl_mujoco/GSL-Stage{1,2,3}-v0``.

Importing this package registers them, so either works:

    import gsl_mujoco.envs; gymnasium.make("gsl_mujoco/GSL-Stage1-v0")
    gymnasium.make("gsl_mujoco.envs:gsl_mujoco/GSL-Stage1-v0")     # gymnasium imports the module

Gymnasium >= 1.0 loads no entry-point plugins, so a bare ``import gymnasium`` does not register the
ids: import this package (or use the ``module:id`` form) first.

Each id also has a vector entry point, the batched Mission (``envs/vector.py``)::

    gymnasium.make_vec("gsl_mujoco/GSL-Stage1-v0", num_envs=16, vectorization_mode="vector_entry_point",
                       drones_per_plume=8)
"""
from __future__ import annotations

__all__ = ["register_envs", "ENV_IDS"]

# id -> stage; the episode limit is T_s + T_max = 3000 control steps (paper V-A).
ENV_IDS = {"gsl_mujoco/GSL-Stage1-v0": "stage1", "gsl_mujoco/GSL-Stage2-v0": "stage2",
           "gsl_mujoco/GSL-Stage3-v0": "stage3"}


def register_envs() -> None:
    """Register the three ids with gymnasium; calling it again changes nothing."""
    import gymnasium

    from ..config import STAGES

    for env_id, stage in ENV_IDS.items():
        if env_id in gymnasium.registry:
            continue
        gymnasium.register(id=env_id, entry_point="gsl_mujoco.envs.gsl_env:GSLEnv",
                           vector_entry_point="gsl_mujoco.envs.vector:GSLVectorEnv",
                           max_episode_steps=STAGES[stage].episode_steps, kwargs={"stage": stage})


register_envs()
