"""Policies beside PPO: the scripted strikers and the baselines (SB3-style ``predict``); and
PPO's own as ``rl train`` saves them, without pickle (:mod:`~rl.policies.format`)."""

from rl.policies.format import SavedPolicy, load_policy, policy_for, save_policy

__all__ = ["SavedPolicy", "load_policy", "policy_for", "save_policy"]
