"""The codec of PPO's ``ActorCriticPolicy``: its state dict (``policy.*``) and Adam state
(``optimizer.*``) in the tensors, its keyword arguments in the JSON; decoded into the policy,
into ``PPO(policy_kwargs=...)`` (``rl train --init-from``) and its optimizer."""

from __future__ import annotations

from typing import Any

from armstrike import UserError
from rl.policies.format.common import EXTRACTORS, checked_params, policy_meta
from rl.policies.format.files import ACTIVATIONS, space

__all__ = ["decode_ppo", "encode_ppo", "policy_state", "ppo_kwargs", "restore_optimizer"]

_DEFAULTS: dict[str, Any] = {"ortho_init": True, "squash_output": False, "full_std": True, "use_expln": False,
                             "normalize_images": True, "share_features_extractor": True,
                             "optimizer_kwargs": {"eps": 1e-5}}
"""ActorCriticPolicy's defaults under PPO (Adam's eps 1e-5 is SB3's; the activation's, Tanh,
is compared by class)."""
_POLICY_KWARGS = ("net_arch", "log_std_init", "ortho_init", "use_sde", "squash_output", "full_std", "use_expln",
                  "normalize_images", "share_features_extractor")


def encode_ppo(model: Any, action_power: float) -> tuple[dict[str, Any], dict[str, Any]]:
    """A PPO model's policy JSON (without the files' own entries) and tensors; ``action_power``:
    the action curve it trains through (:mod:`rl.vec.curve`).

    Raises:
        ValueError: a policy this format does not hold (another extractor, optimizer or activation).
    """
    import torch

    policy = model.policy
    if type(policy).__name__ not in EXTRACTORS or type(policy).__module__ != "stable_baselines3.common.policies":
        raise ValueError(f"only {', '.join(EXTRACTORS)}, SACPolicy and TQCPolicy can be saved, not "
                         f"{type(policy).__name__}")
    params, activation = checked_params(policy)
    if params["optimizer_class"] is not torch.optim.Adam:
        raise ValueError("only an Adam optimizer can be saved")
    tensors, aliases, seen = {}, {}, {}
    for k, v in policy.state_dict().items():  # a shared CNN is in the state dict three times: kept once
        first = seen.setdefault(v.data_ptr(), k) if v.numel() else k
        if first != k:
            aliases[k] = first
        else:
            tensors[f"policy.{k}"] = v.detach().cpu().contiguous()
    opt = policy.optimizer.state_dict()
    for i, state in opt["state"].items():
        tensors |= {f"optimizer.{i}.{k}": v.detach().cpu().contiguous() for k, v in state.items()}
    groups = [dict(g) for g in opt["param_groups"]]
    head = {"algorithm": "PPO", "policy_class": type(policy).__name__,
            "policy_kwargs": {k: params.get(k) for k in _POLICY_KWARGS if k in params}
            | {"activation_fn": activation, "share_features_extractor": policy.share_features_extractor},
            **({"tensor_aliases": aliases} if aliases else {})}
    meta, norm_tensors = policy_meta(model, head, {"class": "Adam", "kwargs": params["optimizer_kwargs"],
                                                   "param_groups": groups}, action_power)
    return meta, tensors | norm_tensors


def _policy_kwargs(meta: dict[str, Any]) -> dict[str, Any]:
    """The ``ActorCriticPolicy`` keyword arguments that rebuild the saved policy.

    Raises:
        UserError: a class the JSON names that this loader does not build.
    """
    import torch

    kw = dict(meta.get("policy_kwargs") or {})
    activation = kw.pop("activation_fn", "Tanh")
    optimizer = meta.get("optimizer") or {}
    if (EXTRACTORS.get(meta.get("policy_class")) != meta.get("features_extractor")  # type: ignore[arg-type]
            or activation not in ACTIVATIONS or optimizer.get("class") != "Adam"):
        raise UserError(f"a policy JSON naming {meta.get('policy_class')}, {meta.get('features_extractor')}, "
                        f"{activation} and {optimizer.get('class')}: this rl loads "
                        f"{' or '.join(f'{p} with {e}' for p, e in EXTRACTORS.items())}, "
                        f"{'/'.join(ACTIVATIONS)} and Adam")
    kw = {k: v for k, v in kw.items() if v is not None and k in _POLICY_KWARGS}
    if isinstance(kw.get("net_arch"), dict):
        kw["net_arch"] = {k: list(v) for k, v in kw["net_arch"].items()}
    return kw | {"activation_fn": getattr(torch.nn, activation), "optimizer_kwargs": dict(optimizer.get("kwargs") or {})}


def ppo_kwargs(meta: dict[str, Any]) -> dict[str, Any]:
    """``policy_kwargs`` of a ``PPO`` whose policy has the saved one's shape: those that differ
    from SB3's defaults (``use_sde`` is PPO's own argument; ``rl train`` uses none).

    Raises:
        UserError: a class the JSON names that this loader does not build, or gSDE.
    """
    import torch

    kw = _policy_kwargs(meta)
    if kw.pop("use_sde", False):
        raise UserError("the policy JSON's policy uses gSDE (use_sde): rl train does not")
    out = {k: v for k, v in kw.items() if k != "activation_fn" and (k not in _DEFAULTS or _DEFAULTS[k] != v)}
    if kw["activation_fn"] is not torch.nn.Tanh:
        out["activation_fn"] = kw["activation_fn"]
    return out


def policy_state(meta: dict[str, Any], tensors: dict[str, Any]) -> dict[str, Any]:
    """The policy's state dict among a saved policy's tensors (its ``policy.*``), each of the
    JSON's ``tensor_aliases`` (a features extractor the actor and the critic share, under its
    three names) given the tensor it names."""
    state = {k.removeprefix("policy."): v for k, v in tensors.items() if k.startswith("policy.")}
    for alias, name in (meta.get("tensor_aliases") or {}).items():
        if name not in state:
            raise KeyError(f"tensor_aliases: {alias} names {name}, which the weights do not hold")
        state[alias] = state[name]
    return state


def restore_optimizer(policy: Any, meta: dict[str, Any], tensors: dict[str, Any]) -> None:
    """Load the saved Adam state into ``policy.optimizer`` (as ``PPO.load`` does)."""
    state: dict[int, dict[str, Any]] = {}
    for key, value in tensors.items():
        if key.startswith("optimizer."):
            _, i, name = key.split(".", 2)
            state.setdefault(int(i), {})[name] = value
    groups = [{k: tuple(v) if k == "betas" else v for k, v in g.items()} for g in meta["optimizer"]["param_groups"]]
    policy.optimizer.load_state_dict({"state": state, "param_groups": groups})


def decode_ppo(meta: dict[str, Any], tensors: dict[str, Any], name: str) -> Any:
    """The saved ``ActorCriticPolicy`` (or ``MultiInputActorCriticPolicy``; CPU, eval mode).

    Raises:
        UserError: naming ``name``: the weights do not fit the architecture the JSON names.
    """
    from stable_baselines3.common import policies

    kwargs = _policy_kwargs(meta)
    try:
        policy = getattr(policies, meta["policy_class"])(space(meta["observation_space"]), space(meta["action_space"]),
                                                         lambda _: 0.0, **kwargs)
        policy.load_state_dict(policy_state(meta, tensors))
    except (KeyError, TypeError, ValueError, RuntimeError) as exc:
        raise UserError(f"{name}: the weights do not fit the architecture it names ({exc})") from exc
    policy.set_training_mode(False)
    return policy
