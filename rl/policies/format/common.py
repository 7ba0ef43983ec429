"""What the codecs share: the checks every saved policy passes (an extractor the format holds,
an activation the JSON may name) and the JSON's entries after the class's own (spaces,
normalisation, action curve, optimizer, counters)."""

from __future__ import annotations

from typing import Any

from rl.policies.format.files import ACTIVATIONS, FORMAT, space_json
from rl.policies.format.normalization import capture_normalization

__all__ = ["EXTRACTORS", "checked_params", "policy_meta"]

EXTRACTORS = {"ActorCriticPolicy": "FlattenExtractor", "MultiInputActorCriticPolicy": "CombinedExtractor"}
"""The policy classes PPO's codec holds, each with its features extractor at SB3's defaults (an
MLP on the vector; a CNN on the pixels source's frame beside the arm's slots). Off-policy actors
hold the FlattenExtractor."""


def checked_params(policy: Any) -> tuple[dict[str, Any], str]:
    """An SB3 policy's constructor parameters and its activation's name.

    Raises:
        ValueError: another features extractor than the class's own in :data:`EXTRACTORS` (the
            FlattenExtractor for an off-policy actor) at its defaults, or an activation a policy
            JSON may not name.
    """
    import torch

    params = policy._get_constructor_parameters()
    extractor = EXTRACTORS.get(type(policy).__name__, "FlattenExtractor")
    if params["features_extractor_class"].__name__ != extractor or params["features_extractor_kwargs"]:
        raise ValueError(f"only the {extractor} at its defaults can be saved with {type(policy).__name__}")
    activation = params["activation_fn"].__name__
    if params["activation_fn"] is not getattr(torch.nn, activation, None) or activation not in ACTIVATIONS:
        raise ValueError(f"activation {activation}: use one of {', '.join(ACTIVATIONS)}")
    return params, activation


def policy_meta(model: Any, head: dict[str, Any], optimizer: dict[str, Any] | None,
                action_power: float) -> tuple[dict[str, Any], dict[str, Any]]:
    """A model's policy JSON (``head``: the class's own entries, after ``format``) and its
    VecNormalize statistics' tensors."""
    normalization, norm_tensors = capture_normalization(model.get_vec_normalize_env())
    policy = model.policy
    meta = {
        "format": FORMAT,
        **head,
        "features_extractor": EXTRACTORS.get(type(policy).__name__, "FlattenExtractor"),
        "observation_space": space_json(policy.observation_space),
        "action_space": space_json(policy.action_space),
        "obs_normalization": normalization,
        "action_power": float(action_power),
        "optimizer": optimizer,
        "num_timesteps": int(model.num_timesteps),
        "n_updates": int(getattr(model, "_n_updates", 0)),
    }
    return meta, norm_tensors
