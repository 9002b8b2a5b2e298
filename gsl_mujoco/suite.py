"""The gsl-mujoco task suite, shaped like dm_control.suite: ``load(domain_name, task_name, ...)``.

    env = load("gsl", "stage1", task_kwargs={"random": 0, "vehicle": "quadrotor"})
    ts = env.reset()

task_kwargs: random (seed or RandomState), vehicle ("kinematic" | "quadrotor"), stability_class
("A".."G"), obstacles ((min, max) spheres per episode), device (Warp device of the plume), and the
hooks/configs of gsl_mujoco.tasks.gsl.make. environment_kwargs go to the control.Environment
(time_limit [s], default (T_s + T_max) * 0.1 s).
"""
from __future__ import annotations

from .config import ConfigError

__all__ = ["load", "ALL_TASKS", "DOMAINS"]

ALL_TASKS = (("gsl", "stage1"), ("gsl", "stage2"), ("gsl", "stage3"))
DOMAINS = ("gsl",)


def load(domain_name: str = "gsl", task_name: str = "stage1", task_kwargs: dict | None = None,
         environment_kwargs: dict | None = None):
    """The dm_env.Environment of (domain_name, task_name); unknown names raise ConfigError."""
    if domain_name not in DOMAINS:
        raise ConfigError(f"domain_name = {domain_name!r} is not one of {list(DOMAINS)}")
    from .tasks import gsl

    if task_name not in gsl.SUITE:
        raise ConfigError(f"task_name = {task_name!r} is not a task of domain {domain_name!r}; "
                          f"tasks: {sorted(gsl.SUITE)}")
    return gsl.SUITE[task_name](environment_kwargs=environment_kwargs, **(task_kwargs or {}))
