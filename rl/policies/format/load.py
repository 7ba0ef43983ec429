"""Saving a model's policy, and loading one back: :class:`SavedPolicy` (SB3's ``predict``, the
training's normalisation and action curve applied) and the pickle gate (:func:`policy_for`)."""

from __future__ import annotations

import logging
from pathlib import Path
from typing import Any

import numpy as np

from armstrike import UserError
from rl.policies.action_curve import action_curve
from rl.policies.format.files import policy_files, read_policy, write_policy
from rl.policies.format.normalization import ObsNormalizer, check_normalization, normalizer_for
from rl.policies.format.off_policy import OFF_POLICY, decode_actor, encode_actor
from rl.policies.format.ppo import decode_ppo, encode_ppo

__all__ = ["SavedPolicy", "load_policy", "policy_for", "save_policy"]

log = logging.getLogger(__name__)


def save_policy(model: Any, zip_path: Path, action_power: float) -> Path:
    """Write ``model``'s policy beside ``zip_path`` as ``X.safetensors`` and ``X.json``.

    Args:
        model: an SB3 PPO model whose policy is an ``ActorCriticPolicy`` on Box spaces, or a
            SAC or TQC model (sb3-contrib), whose actor alone is saved (what acts; the critics
            and the optimizers stay in SB3's zip, for a resume).
        zip_path: where SB3's own zip of it lies (or would); only its name is used.
        action_power: the action curve the model trains through (``rl train --action-power``;
            1: none), which the loaded policy applies.

    Returns:
        The JSON's path. Each file is written atomically, the weights first.
    """
    encode = encode_actor if type(model.policy).__name__ in OFF_POLICY else encode_ppo
    meta, tensors = encode(model, action_power)
    return write_policy(tensors, meta, zip_path)


class SavedPolicy:
    """A policy rebuilt from its safetensors and JSON, with SB3's ``predict``.

    Attributes:
        policy: the SB3 ``ActorCriticPolicy`` (CPU, eval mode).
        num_timesteps: the env steps it was trained for.
        meta: its JSON.
        path: its JSON's path.
        normalizer: the training's observation normalisation (None: none), applied by :meth:`predict`.
        action_power: the action curve it was trained through (:mod:`rl.vec.curve`; 1: none).
    """

    def __init__(self, policy: Any, meta: dict[str, Any], path: Path,
                 normalizer: ObsNormalizer | None = None) -> None:
        self.policy, self.meta, self.path, self.normalizer = policy, meta, path, normalizer
        self.num_timesteps = int(meta.get("num_timesteps", 0))
        self.action_power = float(meta.get("action_power", 1.0))

    def predict(self, observation: np.ndarray, state: tuple[np.ndarray, ...] | None = None,
                episode_start: np.ndarray | None = None,
                deterministic: bool = False) -> tuple[np.ndarray, tuple[np.ndarray, ...] | None]:
        """SB3's ``predict``: actions for one observation ``(obs_dim,)`` or a batch ``(n, obs_dim)``
        (normalised as in training, clipped to the action space, through the action curve), and
        the recurrent state (None)."""
        if self.normalizer is not None:
            observation = self.normalizer(observation)
        action, state = self.policy.predict(observation, state, episode_start, deterministic)
        return action_curve(action, self.action_power), state


def load_policy(path: Path) -> SavedPolicy:
    """Rebuild a policy ``rl train`` saved (:func:`save_policy`), without unpickling.

    Args:
        path: the policy JSON, its safetensors, or the SB3 zip they lie beside.

    Raises:
        UserError: the files are missing, not this format, or do not fit the JSON.
    """
    meta, tensors = read_policy(path)
    json_path = policy_files(Path(path))[0]
    check_normalization(meta, tensors, str(json_path))
    power = meta.get("action_power", 1.0)
    if not isinstance(power, (int, float)) or not 1.0 <= power <= 4.0:
        raise UserError(f"{json_path}: action_power {power!r} is not a number in [1, 4]")
    decode = decode_actor if meta.get("policy_class") in OFF_POLICY else decode_ppo
    return SavedPolicy(decode(meta, tensors, str(json_path)), meta, json_path, normalizer_for(meta, tensors))


def policy_for(zip_path: Path, allow_pickle: bool = False, flag: str = "--allow-pickle") -> Any:
    """The policy of an SB3 zip ``rl train`` wrote: from its safetensors and JSON when they lie
    beside it; else, with ``allow_pickle`` only, SB3's ``PPO.load`` of the zip itself.

    Args:
        zip_path: ``model.zip``, ``best_model.zip``, a checkpoint, or a zip from elsewhere.
        allow_pickle: load a zip with no JSON beside it by unpickling it (runs its code).
        flag: the option that sets ``allow_pickle``, for the message.

    Returns:
        An object with SB3's ``predict`` and ``num_timesteps``.

    Raises:
        UserError: no JSON beside the zip and no ``allow_pickle``, or files that do not load.
    """
    zip_path = Path(zip_path)
    json_path, _ = policy_files(zip_path)
    if json_path.is_file():
        return load_policy(json_path)
    if not allow_pickle:
        raise UserError(f"{zip_path}: no {json_path.name} beside it (not saved by this rl's `rl train`): loading "
                        f"an SB3 zip unpickles it, which runs any code inside; pass {flag} if you trust the file")
    from stable_baselines3 import PPO

    log.warning("%s: unpickled with SB3's PPO.load (%s)", zip_path, flag)
    try:
        return PPO.load(zip_path, device="cpu")
    except (ValueError, KeyError, OSError, RuntimeError, AssertionError) as exc:
        raise UserError(f"cannot load {zip_path}: {exc}") from exc
