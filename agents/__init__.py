"""Learning agents (installed as ``gsl_mujoco.agents``; the folder keeps the name ``agents``).

Import it as ``gsl_mujoco.agents``: nothing named plain ``agents`` is installed, so this package
cannot clash with other distributions that ship a top-level ``agents`` module.
"""
