"""One policy episode in one env, for the level tests."""

from __future__ import annotations

from typing import Any


def play(env: Any, policy: Any, seed: int = 0, options: dict[str, Any] | None = None) -> dict[str, Any]:
    """Reset ``env`` with ``seed`` (and reset ``options``), step ``policy.predict`` until the episode
    ends or runs out of steps; the last step's info."""
    obs, info = env.reset(seed=seed, options=options)
    for _ in range(env.unwrapped.config.max_steps):
        obs, _, term, trunc, info = env.step(policy.predict(obs)[0])
        if term or trunc:
            break
    return info
