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

    if isinstance(venv.obs_rms, dict):  # a Dict observation: the keys it normalises (the pixels source's arm)
        keys = list(venv.norm_obs_keys)
        stats = {f"obs_rms.{k}": venv.obs_rms[k] for k in keys} | {"ret_rms": venv.ret_rms}
        count = float(venv.obs_rms[keys[0]].count) if keys else 0.0
    elif isinstance(venv.obs_rms, RunningMeanStd):
        keys, stats, count = None, {"obs_rms": venv.obs_rms, "ret_rms": venv.ret_rms}, float(venv.obs_rms.count)
    else:
        raise ValueError("only a VecNormalize of a Box observation, or of a Dict's Boxes, can be saved")
    meta = {"kind": "VecNormalize", "norm_obs": bool(venv.norm_obs), "norm_reward": bool(venv.norm_reward),
            "clip_obs": float(venv.clip_obs), "clip_reward": float(venv.clip_reward),
            "epsilon": float(venv.epsilon), "gamma": float(venv.gamma),
            "obs_count": count, "ret_count": float(venv.ret_rms.count)} | ({"norm_obs_keys": keys} if keys is not None
                                                                             else {})
    tensors = {f"{name}.{stat}": torch.as_tensor(np.asarray(getattr(rms, stat), np.float64))
               for name, rms in stats.items() for stat in ("mean", "var")}
    return meta, tensors


def _obs_stats(meta: dict[str, Any]) -> dict[str | None, str]:
    """Each normalised part of the observation (None: the whole vector; else a Dict's key) and
    the prefix of its statistics' tensors."""
    keys = meta["obs_normalization"].get("norm_obs_keys")
    return {None: "obs_rms"} if keys is None else {str(k): f"obs_rms.{k}" for k in keys}


class ObsNormalizer:
    """``VecNormalize``'s observation transform, frozen: ``clip((obs - mean) / sqrt(var + eps))``.

    A ``Dict`` observation (the pixels source) has its ``norm_obs_keys`` normalised, each by its
    own statistics, and the rest (the frame) left as it is.

    Args:
        meta: a policy JSON (its ``obs_normalization``).
        tensors: its ``obs_rms.mean`` and ``obs_rms.var`` (a Dict's: ``obs_rms.KEY.mean``, ...).
    """

    def __init__(self, meta: dict[str, Any], tensors: dict[str, Any]) -> None:
        norm = meta["obs_normalization"]
        self.stats = {key: (np.asarray(tensors[f"{p}.mean"].numpy(), np.float64),
                            np.asarray(tensors[f"{p}.var"].numpy(), np.float64)) for key, p in _obs_stats(meta).items()}
        self.clip, self.epsilon = float(norm["clip_obs"]), float(norm["epsilon"])

    def _one(self, obs: Any, key: str | None) -> np.ndarray:
        mean, var = self.stats[key]
        return np.clip((np.asarray(obs, np.float64) - mean) / np.sqrt(var + self.epsilon), -self.clip,
                       self.clip).astype(np.float32)

    def __call__(self, obs: Any) -> Any:
        if isinstance(obs, dict):
            return {k: self._one(v, k) if k in self.stats else v for k, v in obs.items()}
        return self._one(obs, None)


def normalizer_for(meta: dict[str, Any], tensors: dict[str, Any]) -> ObsNormalizer | None:
    """The frozen observation transform a saved policy was trained under (None: none)."""
    norm = meta.get("obs_normalization")
    return ObsNormalizer(meta, tensors) if norm is not None and norm["norm_obs"] else None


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
    obs_space = meta["observation_space"]
    keys = norm.get("norm_obs_keys")
    if keys is not None and (not isinstance(keys, list) or obs_space.get("type") != "Dict"
                             or any(k not in obs_space["spaces"] for k in keys)):
        raise UserError(f"{name}: obs_normalization's norm_obs_keys {keys!r} are not keys of its Dict observation")
    for key, prefix in _obs_stats(meta).items():
        part = obs_space if key is None else obs_space["spaces"][key]
        shape = tuple(int(n) for n in part["shape"])
        for t in (f"{prefix}.mean", f"{prefix}.var"):
            if t not in tensors or tuple(tensors[t].shape) != shape:
                raise UserError(f"{name}: its weights hold no {t} of the observation's shape {shape}")
        if float(tensors[f"{prefix}.var"].min()) < 0:
            raise UserError(f"{name}: {prefix}.var has a negative entry")


def restore_normalization(venv: Any, meta: dict[str, Any], tensors: dict[str, Any]) -> None:
    """Put a saved run's ``VecNormalize`` statistics into ``venv`` (a resume, or ``--init-from``)."""
    norm = meta["obs_normalization"]
    parts = [(venv.ret_rms, "ret_rms", float(norm["ret_count"]))] + [
        (venv.obs_rms if key is None else venv.obs_rms[key], prefix, float(norm["obs_count"]))
        for key, prefix in _obs_stats(meta).items()]
    for rms, prefix, count in parts:
        rms.mean = np.array(tensors[f"{prefix}.mean"].numpy(), np.float64)
        rms.var = np.array(tensors[f"{prefix}.var"].numpy(), np.float64)
        rms.count = count
