"""Residual-RL agents (stable-baselines3) on top of the classical controllers."""
