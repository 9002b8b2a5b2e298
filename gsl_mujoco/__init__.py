"""gsl-mujoco: autonomous gas source localization with small drones.

A re-implementation of Giri, Zhao, Huynh, Chen, "Information-Guided Safe Reinforcement Learning for
Autonomous Gas Source Localization using sUAS": a Warp plume world (stable-fluid wind and Lagrangian
Gaussian puffs), a MuJoCo quadrotor, the paper's onboard autonomy and its residual SAC agent.
"""
__version__ = "0.1.0"
