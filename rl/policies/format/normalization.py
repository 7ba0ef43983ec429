"""A run's ``VecNormalize`` statistics in a saved policy: captured (``obs_rms.*``, ``ret_rms.*``
tensors, the settings in the JSON's ``obs_normalization``), checked, applied frozen
(:class:`ObsNormalizer`) and restored into a vector env (a resume, ``--init-from``)."""

from __future__ import annotations

from typing import Any

import numpy as np

from armstrike import UserError

__all__ = ["ObsNormalizer", "capture_normalization", "check_normalization", "normalizer_for",
           "restore_normalization"]

_NORM_KEYS = ("norm_obs", "norm_reward", "clip_obs", "clip_reward", "epsilon", "gamma", "obs_count", "ret_count")
"""What ``obs_normalization`` holds (the ``obs_rms.mean``/``.var`` and ``ret_rms.mean``/``.var``
tensors hold the rest)."""


def capture_normalization(venv: Any) -> tuple[dict[str, Any] | None, dict[str, Any]]:
    """A ``VecNormalize``'s settings (for the JSON) and statistics (float64 tensors); ``None, {}``
    for no normalisation (``venv`` None)."""
    import torch

    if venv is None:
        return None, {}
    from stable_baselines3.common.running_mean_std import RunningMeanStd

    if not isinstance(venv.obs_rms, RunningMeanStd):
        raise ValueError("only a VecNormalize of a Box observation can be saved")
    meta = {"kind": "VecNormalize", "norm_obs": bool(venv.norm_obs), "norm_reward": bool(venv.norm_reward),
            "clip_obs": float(venv.clip_obs), "clip_reward": float(venv.clip_reward),
            "epsilon": float(venv.epsilon), "gamma": float(venv.gamma),
            "obs_count": float(venv.obs_rms.count), "ret_count": float(venv.ret_rms.count)}
    tensors = {f"{name}.{stat}": torch.as_tensor(np.asarray(getattr(getattr(venv, name), stat), np.float64))
               for name in ("obs_rms", "ret_rms") for stat in ("mean", "var")}
    return meta, tensors


class ObsNormalizer:
    """``VecNormalize``'s observation transform, frozen: ``clip((obs - mean) / sqrt(var + eps))``.

    Args:
        meta: a policy JSON's ``obs_normalization``.
        tensors: its ``obs_rms.mean`` and ``obs_rms.var``.
    """

    def __init__(self, meta: dict[str, Any], tensors: dict[str, Any]) -> None:
        self.mean = np.asarray(tensors["obs_rms.mean"].numpy(), np.float64)
        self.var = np.asarray(tensors["obs_rms.var"].numpy(), np.float64)
        self.clip, self.epsilon = float(meta["clip_obs"]), float(meta["epsilon"])

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        out = np.clip((np.asarray(obs, np.float64) - self.mean) / np.sqrt(self.var + self.epsilon), -self.clip,
                      self.clip)
        return out.astype(np.float32)


def normalizer_for(meta: dict[str, Any], tensors: dict[str, Any]) -> ObsNormalizer | None:
    """The frozen observation transform a saved policy was trained under (None: none)."""
    norm = meta.get("obs_normalization")
    return ObsNormalizer(norm, tensors) if norm is not None and norm["norm_obs"] else None


def check_normalization(meta: dict[str, Any], tensors: dict[str, Any], name: str) -> None:
    """Refuse an ``obs_normalization`` that is not a VecNormalize's, or statistics that do not fit
    the observation.

    Raises:
        UserError: naming ``name`` (the policy JSON).
    """
    norm = meta.get("obs_normalization")
    if norm is None:
        return
    if not isinstance(norm, dict) or norm.get("kind") != "VecNormalize" or any(k not in norm for k in _NORM_KEYS):
        raise UserError(f"{name}: obs_normalization is not a VecNormalize's ({', '.join(_NORM_KEYS)})")
    shape = tuple(int(n) for n in meta["observation_space"]["shape"])
    for key in ("obs_rms.mean", "obs_rms.var"):
        if key not in tensors or tuple(tensors[key].shape) != shape:
            raise UserError(f"{name}: its weights hold no {key} of the observation's shape {shape}")
    if float(tensors["obs_rms.var"].min()) < 0:
        raise UserError(f"{name}: obs_rms.var has a negative entry")


def restore_normalization(venv: Any, meta: dict[str, Any], tensors: dict[str, Any]) -> None:
    """Put a saved run's ``VecNormalize`` statistics into ``venv`` (a resume, or ``--init-from``)."""
    norm = meta["obs_normalization"]
    for name in ("obs_rms", "ret_rms"):
        rms = getattr(venv, name)
        rms.mean = np.array(tensors[f"{name}.mean"].numpy(), np.float64)
        rms.var = np.array(tensors[f"{name}.var"].numpy(), np.float64)
    venv.obs_rms.count, venv.ret_rms.count = float(norm["obs_count"]), float(norm["ret_count"])
