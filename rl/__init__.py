"""The BucketStrike environment, the scripted striker, PPO training and the paper's evaluation.

Importing :mod:`rl` registers the gymnasium ids in :data:`ENV_IDS`:

- ``BucketStrike-Oracle-v0``: ball and bucket from the simulator, ball start y in U(-0.1, 0.1) m.
- ``BucketStrike-Detector-v0``: the same from the detector on the top-down frame
  (pass ``detector=`` to :func:`gymnasium.make`, or use the batched VecEnv wrapper).
- ``BucketStrikePaper-Oracle-v0`` / ``BucketStrikePaper-Detector-v0``: the paper's
  training set-up, y in U(-0.005, 0.005) m.
"""

from __future__ import annotations

from gymnasium.envs.registration import register, registry

from rl.config import EnvConfig, RewardConfig, RolloutConfig
from rl.env import BucketStrikeEnv
from rl.striker import ScriptedStriker, StrikerConfig

__all__ = [
    "ENV_IDS",
    "BucketStrikeEnv",
    "EnvConfig",
    "RewardConfig",
    "RolloutConfig",
    "ScriptedStriker",
    "StrikerConfig",
    "env_config_for",
]

_VARIANTS = {
    "BucketStrike": 0.1,
    "BucketStrikePaper": 0.005,
}
_SOURCES = {"Oracle": "oracle", "Detector": "detector"}

ENV_IDS: tuple[str, ...] = tuple(
    f"{name}-{src}-v0" for name in _VARIANTS for src in _SOURCES
)
"""Every registered env id."""


def env_config_for(env_id: str) -> EnvConfig:
    """The :class:`EnvConfig` that the registered ``env_id`` builds."""
    name, src, _ = env_id.split("-")
    return EnvConfig(source=_SOURCES[src], ball_y_range_m=_VARIANTS[name])  # type: ignore[arg-type]


for _id in ENV_IDS:
    if _id not in registry:
        register(
            id=_id,
            entry_point="rl.env:BucketStrikeEnv",
            kwargs={"config": env_config_for(_id)},
            max_episode_steps=None,
        )
