"""dm_control tasks of gsl-mujoco: the domain ``gsl`` with the curriculum tasks stage1..stage3
(gsl_mujoco/tasks/gsl.py). Load them with ``gsl_mujoco.suite.load("gsl", "stage1")``."""
