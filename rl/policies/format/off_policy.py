"""The codec of SAC's and TQC's (sb3-contrib) policies: their actor alone (``policy.actor.*``;
what acts: the critics and the optimizers stay in SB3's zip, for a resume)."""

from __future__ import annotations

from typing import Any

from armstrike import UserError
from rl.policies.format.common import checked_params, policy_meta
from rl.policies.format.files import ACTIVATIONS, space

__all__ = ["OFF_POLICY", "decode_actor", "encode_actor"]

OFF_POLICY = {"SACPolicy": "SAC", "TQCPolicy": "TQC"}
"""Off-policy policy classes this codec saves and loads (their actor), by name: algorithm."""
_ACTOR_KWARGS = ("net_arch", "log_std_init", "use_sde", "use_expln", "clip_mean", "normalize_images", "n_critics",
                 "n_quantiles", "share_features_extractor")


def encode_actor(model: Any, action_power: float) -> tuple[dict[str, Any], dict[str, Any]]:
    """A SAC or TQC model's policy JSON (its actor's kwargs, the normalisation) and tensors."""
    policy = model.policy
    params, activation = checked_params(policy)
    tensors = {f"policy.actor.{k}": v.detach().cpu().contiguous() for k, v in policy.actor.state_dict().items()}
    head = {"algorithm": OFF_POLICY[type(policy).__name__], "policy_class": type(policy).__name__, "parts": "actor",
            "policy_kwargs": {k: params[k] for k in _ACTOR_KWARGS if k in params}
            | {"activation_fn": activation, "share_features_extractor": policy.share_features_extractor}}
    meta, norm_tensors = policy_meta(model, head, None, action_power)
    return meta, tensors | norm_tensors


def decode_actor(meta: dict[str, Any], tensors: dict[str, Any], name: str) -> Any:
    """A SAC or TQC policy with the saved actor (its critics untrained: only the actor acts)."""
    import torch

    kw = dict(meta.get("policy_kwargs") or {})
    activation = kw.pop("activation_fn", "ReLU")
    if meta.get("features_extractor") != "FlattenExtractor" or activation not in ACTIVATIONS:
        raise UserError(f"{name}: a policy with {meta.get('features_extractor')} and {activation}: this rl "
                        f"loads FlattenExtractor and {'/'.join(ACTIVATIONS)}")
    kw = {k: v for k, v in kw.items() if k in _ACTOR_KWARGS}
    if meta["policy_class"] == "SACPolicy":
        from stable_baselines3.sac.policies import SACPolicy as cls
        kw.pop("n_quantiles", None)
    else:
        try:
            from sb3_contrib.tqc.policies import TQCPolicy as cls
        except ImportError as exc:
            raise UserError(f"{name}: a TQC policy needs sb3-contrib (pip install sb3-contrib)") from exc
    try:
        policy = cls(space(meta["observation_space"]), space(meta["action_space"]), lambda _: 0.0,
                     activation_fn=getattr(torch.nn, activation), **kw)
        actor = {k.removeprefix("policy.actor."): v for k, v in tensors.items() if k.startswith("policy.actor.")}
        policy.actor.load_state_dict(actor)
    except (KeyError, TypeError, ValueError, RuntimeError) as exc:
        raise UserError(f"{name}: the weights do not fit the architecture it names ({exc})") from exc
    policy.set_training_mode(False)
    return policy
