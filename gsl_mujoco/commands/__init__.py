"""Subcommands of ``gsl``; see gsl_mujoco.cli for the contract each module follows."""
