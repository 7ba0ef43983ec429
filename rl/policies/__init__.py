"""Policies beside PPO: the scripted strikers and the baselines (SB3-style ``predict``)."""
