"""A saved policy's files: ``X.safetensors`` (its tensors) and ``X.json`` (:data:`FORMAT`: what
they are, their SHA-256 and the gym spaces), beside the SB3 zip ``X.zip`` they stand for."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

from armstrike import UserError, atomic_path, file_sha256, read_json, write_json

__all__ = ["ACTIVATIONS", "FORMAT", "check_spaces", "policy_algorithm", "policy_files", "read_policy", "space",
           "space_json", "write_policy"]

FORMAT = "armstrike.sb3-policy/1"
"""The ``format`` of a policy JSON this package writes and reads."""
UNIFORM_OVER = 64
"""A Box of more entries than this with one low and one high bound (a frame's) holds each once."""
ACTIVATIONS = ("Tanh", "ReLU", "ELU", "LeakyReLU", "GELU", "SiLU", "Sigmoid")
"""Activations a policy JSON may name (classes of ``torch.nn``)."""


def policy_files(zip_path: Path) -> tuple[Path, Path]:
    """The policy JSON and safetensors beside an SB3 zip (``X.zip`` -> ``X.json``, ``X.safetensors``)."""
    zip_path = Path(zip_path)
    return zip_path.with_suffix(".json"), zip_path.with_suffix(".safetensors")


def policy_algorithm(zip_path: Path) -> str | None:
    """The algorithm (``"ppo"``, ``"sac"``, ``"tqc"``) that the policy JSON beside ``zip_path``
    says its model is; None where there is no such JSON (or it names none)."""
    json_path = policy_files(zip_path)[0]
    if not json_path.is_file():
        return None
    meta = read_json(json_path, invalid_hint="delete it and its checkpoint, or start a new run")
    algorithm = meta.get("algorithm") if isinstance(meta, dict) else None
    return str(algorithm).lower() if algorithm is not None else None


def _bound(x: float) -> float | str:
    return x if math.isfinite(x) else ("inf" if x > 0 else "-inf")


def space_json(space: Any) -> dict[str, Any]:
    """A gym ``Box`` as the JSON holds it (shape, dtype, bounds; infinite bounds as strings), or
    a ``Dict`` of them (the pixels source's frame and arm slots)."""
    from gymnasium import spaces

    if isinstance(space, spaces.Dict):
        return {"type": "Dict", "spaces": {k: space_json(v) for k, v in space.spaces.items()}}
    if not isinstance(space, spaces.Box):
        raise ValueError(f"only Box spaces and Dicts of them can be saved, not {type(space).__name__}")
    low, high = space.low.ravel(), space.high.ravel()
    if low.size > UNIFORM_OVER and (low == low[0]).all() and (high == high[0]).all():  # a frame's: one bound each
        return {"type": "Box", "shape": list(space.shape), "dtype": str(space.dtype),
                "low": _bound(float(low[0])), "high": _bound(float(high[0]))}
    return {"type": "Box", "shape": list(space.shape), "dtype": str(space.dtype),
            "low": [_bound(float(v)) for v in low], "high": [_bound(float(v)) for v in high]}


def space(d: dict[str, Any]) -> Any:
    """The gym ``Box`` (or ``Dict``) of :func:`space_json`'s dict."""
    from gymnasium import spaces

    if d.get("type") == "Dict":
        return spaces.Dict({str(k): space(v) for k, v in d["spaces"].items()})
    if d.get("type") != "Box":
        raise ValueError(f"space type {d.get('type')!r}: only Box and Dict")
    shape, dtype = tuple(int(n) for n in d["shape"]), np.dtype(d["dtype"])
    low, high = (np.full(shape, float(d[b]), dtype) if not isinstance(d[b], list)
                 else np.array([float(v) for v in d[b]], dtype=dtype).reshape(shape) for b in ("low", "high"))
    return spaces.Box(low, high, shape, dtype)


def check_spaces(meta: dict[str, Any] | Any, observation_space: Any, action_space: Any, name: str,
                 fix: str = "start from a run of the same level") -> None:
    """Refuse a saved policy whose spaces are not an env's (as SB3's ``PPO.load`` does).

    Args:
        meta: the policy's JSON, or the loaded policy (:func:`~rl.policies.format.load.policy_for`'s:
            its ``policy`` has the spaces).
        observation_space, action_space: the env's.
        name: what the policy came from (``"--init-from RUN"``), for the message.
        fix: what to do instead, for the message.

    Raises:
        UserError: naming ``name`` and both spaces.
    """
    for what, env_space in (("observation_space", observation_space), ("action_space", action_space)):
        own = space(meta[what]) if isinstance(meta, dict) else getattr(meta.policy, what)
        if own != env_space:
            raise UserError(f"{name}: the policy's {what.replace('_', ' ')} {own} is not the env's {env_space}: {fix}")


def write_policy(tensors: dict[str, Any], meta: dict[str, Any], zip_path: Path) -> Path:
    """Write ``tensors`` as ``X.safetensors``, then ``meta`` as ``X.json`` naming them and their
    SHA-256 (``X``: ``zip_path`` without its suffix), each atomically; returns the JSON's path."""
    import stable_baselines3
    import torch
    from safetensors.torch import save_file

    json_path, weights = policy_files(zip_path)
    with atomic_path(weights) as tmp:
        save_file(tensors, str(tmp))
    meta = meta | {"weights": weights.name, "sha256": file_sha256(weights),
                   "versions": {"stable_baselines3": stable_baselines3.__version__, "torch": torch.__version__}}
    write_json(json_path, meta, indent=2, allow_nan=False)
    return json_path


def read_policy(path: Path) -> tuple[dict[str, Any], dict[str, Any]]:
    """A saved policy's JSON and its tensors (``policy.*``, ``optimizer.*``), checked.

    Args:
        path: the policy JSON, its safetensors, or the SB3 zip they lie beside.

    Raises:
        UserError: a file missing, not this format, or weights that are not the JSON's.
    """
    from safetensors import SafetensorError
    from safetensors.torch import load_file

    path = Path(path)
    json_path, weights = policy_files(path)
    meta = read_json(json_path, "save the policy with `python -m rl train`")
    if not isinstance(meta, dict) or meta.get("format") != FORMAT:
        raise UserError(f"{json_path}: not a policy JSON ({FORMAT}) of `rl train`")
    if not weights.is_file():
        raise UserError(f"{weights}: missing (the weights of {json_path.name})")
    if file_sha256(weights) != meta.get("sha256"):
        raise UserError(f"{weights}: not the weights {json_path.name} was written with (SHA-256 differs)")
    try:
        tensors = load_file(str(weights), device="cpu")
    except (SafetensorError, OSError) as exc:
        raise UserError(f"{weights}: not a safetensors file ({exc})") from exc
    return meta, tensors
