"""PPO policies saved without pickle: safetensors weights plus a JSON of the architecture.

Beside each SB3 zip ``rl train`` writes (``model.zip``, ``best_model.zip``,
``checkpoints/ppo_N_steps.zip``) it writes ``X.safetensors`` (the policy's state dict,
``policy.*``, and its Adam state, ``optimizer.*``) and ``X.json`` (:data:`FORMAT`: the SB3
policy class, ``net_arch``, activation, the observation and action spaces with their
bounds, the log-std and squash settings, the optimizer's settings, the steps trained, the
observation normalisation and the weights' SHA-256). A run trained under ``VecNormalize``
keeps its statistics there too (``obs_rms.*`` and ``ret_rms.*`` tensors, the settings in the
JSON's ``obs_normalization``): :class:`SavedPolicy` normalises each observation as training
did, and a resume restores them. :func:`load_policy` rebuilds the SB3 policy from the JSON and loads the tensors
with ``safetensors.torch.load_file``: no ``torch.load``, nothing unpickled, and the classes
named in the JSON are looked up in fixed tables, never imported by name.

An SB3 zip from elsewhere (no ``X.json`` beside it) holds cloudpickled objects, which run
code when loaded: :func:`policy_for` refuses it unless the caller passes ``allow_pickle``
(``--allow-pickle`` on the command line).

torch, safetensors and SB3 are imported when a policy is saved or loaded, so that
``import rl`` loads none of them.
"""

from __future__ import annotations

import logging
import math
from pathlib import Path
from typing import Any

import numpy as np

from armstrike import UserError, atomic_path, file_sha256, read_json, write_json
from rl.policies.action_curve import action_curve

__all__ = ["FORMAT", "ObsNormalizer", "SavedPolicy", "check_spaces", "load_policy", "policy_algorithm",
           "policy_files", "policy_for", "policy_state", "ppo_kwargs", "read_policy", "restore_normalization",
           "restore_optimizer", "save_policy", "write_policy"]

log = logging.getLogger(__name__)

FORMAT = "armstrike.sb3-policy/1"
"""The ``format`` of a policy JSON this module writes and reads."""
_ACTIVATIONS = ("Tanh", "ReLU", "ELU", "LeakyReLU", "GELU", "SiLU", "Sigmoid")
"""Activations a policy JSON may name (classes of ``torch.nn``)."""
_DEFAULTS: dict[str, Any] = {"ortho_init": True, "squash_output": False, "full_std": True, "use_expln": False,
                             "normalize_images": True, "share_features_extractor": True,
                             "optimizer_kwargs": {"eps": 1e-5}}
"""ActorCriticPolicy's defaults under PPO (Adam's eps 1e-5 is SB3's; the activation's, Tanh,
is compared by class)."""
_POLICY_KWARGS = ("net_arch", "log_std_init", "ortho_init", "use_sde", "squash_output", "full_std", "use_expln",
                  "normalize_images", "share_features_extractor")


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


def _space_json(space: Any) -> dict[str, Any]:
    from gymnasium import spaces

    if not isinstance(space, spaces.Box):
        raise ValueError(f"only Box spaces can be saved, not {type(space).__name__}")
    return {"type": "Box", "shape": list(space.shape), "dtype": str(space.dtype),
            "low": [_bound(float(v)) for v in space.low.ravel()],
            "high": [_bound(float(v)) for v in space.high.ravel()]}


def _space(d: dict[str, Any]) -> Any:
    from gymnasium import spaces

    if d.get("type") != "Box":
        raise ValueError(f"space type {d.get('type')!r}: only Box")
    shape, dtype = tuple(int(n) for n in d["shape"]), np.dtype(d["dtype"])
    low = np.array([float(v) for v in d["low"]], dtype=dtype).reshape(shape)
    high = np.array([float(v) for v in d["high"]], dtype=dtype).reshape(shape)
    return spaces.Box(low, high, shape, dtype)


_NORM_KEYS = ("norm_obs", "norm_reward", "clip_obs", "clip_reward", "epsilon", "gamma", "obs_count", "ret_count")
"""What ``obs_normalization`` holds (the ``obs_rms.mean``/``.var`` and ``ret_rms.mean``/``.var``
tensors hold the rest)."""


def _normalization(venv: Any) -> tuple[dict[str, Any] | None, dict[str, Any]]:
    """A ``VecNormalize``'s settings (for the JSON) and statistics (float64 tensors); ``None, {}``
    for no normalisation."""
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


def _check_normalization(meta: dict[str, Any], tensors: dict[str, Any], name: str) -> None:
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


def _action_power(model: Any) -> float:
    """The power of the action curve the model trains through (a vector-env wrapper with an
    ``action_power``, :class:`rl.vec.action_curve.VecActionCurve`; 1: none)."""
    env = model.get_env()
    while env is not None:
        if hasattr(env, "action_power"):
            return float(env.action_power)
        env = getattr(env, "venv", None)
    return 1.0


_OFF_POLICY = {"SACPolicy": "SAC", "TQCPolicy": "TQC"}
"""Off-policy policy classes this module saves and loads (their actor), by name: algorithm."""
_ACTOR_KWARGS = ("net_arch", "log_std_init", "use_sde", "use_expln", "clip_mean", "normalize_images", "n_critics",
                 "n_quantiles", "share_features_extractor")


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


def _save_actor(model: Any, zip_path: Path) -> Path:
    """A SAC or TQC model's actor (``policy.actor.*``), its kwargs and the normalisation."""
    import torch
    from stable_baselines3.common.torch_layers import FlattenExtractor

    policy = model.policy
    params = policy._get_constructor_parameters()
    if params["features_extractor_class"] is not FlattenExtractor or params["features_extractor_kwargs"]:
        raise ValueError("only the FlattenExtractor can be saved")
    activation = params["activation_fn"].__name__
    if params["activation_fn"] is not getattr(torch.nn, activation, None) or activation not in _ACTIVATIONS:
        raise ValueError(f"activation {activation}: use one of {', '.join(_ACTIVATIONS)}")
    normalization, norm_tensors = _normalization(model.get_vec_normalize_env())
    tensors = {f"policy.actor.{k}": v.detach().cpu().contiguous() for k, v in policy.actor.state_dict().items()}
    meta = {
        "format": FORMAT,
        "algorithm": _OFF_POLICY[type(policy).__name__],
        "policy_class": type(policy).__name__,
        "parts": "actor",
        "policy_kwargs": {k: params[k] for k in _ACTOR_KWARGS if k in params}
        | {"activation_fn": activation, "share_features_extractor": policy.share_features_extractor},
        "features_extractor": "FlattenExtractor",
        "observation_space": _space_json(policy.observation_space),
        "action_space": _space_json(policy.action_space),
        "obs_normalization": normalization,
        "action_power": _action_power(model),
        "optimizer": None,
        "num_timesteps": int(model.num_timesteps),
        "n_updates": int(getattr(model, "_n_updates", 0)),
    }
    return write_policy(tensors | norm_tensors, meta, zip_path)


def save_policy(model: Any, zip_path: Path) -> Path:
    """Write ``model``'s policy beside ``zip_path`` as ``X.safetensors`` and ``X.json``.

    Args:
        model: an SB3 PPO model whose policy is an ``ActorCriticPolicy`` on Box spaces, or a
            SAC or TQC model (sb3-contrib), whose actor alone is saved (what acts; the critics
            and the optimizers stay in SB3's zip, for a resume).
        zip_path: where SB3's own zip of it lies (or would); only its name is used.

    Returns:
        The JSON's path. Each file is written atomically, the weights first.
    """
    import torch
    from stable_baselines3.common.policies import ActorCriticPolicy
    from stable_baselines3.common.torch_layers import FlattenExtractor

    policy = model.policy
    if type(policy).__name__ in _OFF_POLICY:
        return _save_actor(model, zip_path)
    if type(policy) is not ActorCriticPolicy:
        raise ValueError(f"only ActorCriticPolicy, SACPolicy and TQCPolicy can be saved, not {type(policy).__name__}")
    normalization, norm_tensors = _normalization(model.get_vec_normalize_env())
    power = _action_power(model)
    params = policy._get_constructor_parameters()
    if params["features_extractor_class"] is not FlattenExtractor or params["features_extractor_kwargs"]:
        raise ValueError("only the FlattenExtractor can be saved")
    if params["optimizer_class"] is not torch.optim.Adam:
        raise ValueError("only an Adam optimizer can be saved")
    activation = params["activation_fn"].__name__
    if params["activation_fn"] is not getattr(torch.nn, activation, None) or activation not in _ACTIVATIONS:
        raise ValueError(f"activation {activation}: use one of {', '.join(_ACTIVATIONS)}")
    tensors = {f"policy.{k}": v.detach().cpu().contiguous() for k, v in policy.state_dict().items()}
    opt = policy.optimizer.state_dict()
    for i, state in opt["state"].items():
        tensors |= {f"optimizer.{i}.{k}": v.detach().cpu().contiguous() for k, v in state.items()}
    groups = [dict(g) for g in opt["param_groups"]]
    tensors |= norm_tensors
    meta = {
        "format": FORMAT,
        "algorithm": "PPO",
        "policy_class": "ActorCriticPolicy",
        "policy_kwargs": {k: params.get(k) for k in _POLICY_KWARGS if k in params}
        | {"activation_fn": activation, "share_features_extractor": policy.share_features_extractor},
        "features_extractor": "FlattenExtractor",
        "observation_space": _space_json(policy.observation_space),
        "action_space": _space_json(policy.action_space),
        "obs_normalization": normalization,
        "action_power": power,
        "optimizer": {"class": "Adam", "kwargs": params["optimizer_kwargs"], "param_groups": groups},
        "num_timesteps": int(model.num_timesteps),
        "n_updates": int(getattr(model, "_n_updates", 0)),
    }
    return write_policy(tensors, meta, zip_path)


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


def _policy_kwargs(meta: dict[str, Any]) -> dict[str, Any]:
    """The ``ActorCriticPolicy`` keyword arguments that rebuild the saved policy.

    Raises:
        UserError: a class the JSON names that this loader does not build.
    """
    import torch

    kw = dict(meta.get("policy_kwargs") or {})
    activation = kw.pop("activation_fn", "Tanh")
    optimizer = meta.get("optimizer") or {}
    if (meta.get("policy_class") != "ActorCriticPolicy" or meta.get("features_extractor") != "FlattenExtractor"
            or activation not in _ACTIVATIONS or optimizer.get("class") != "Adam"):
        raise UserError(f"a policy JSON naming {meta.get('policy_class')}, {meta.get('features_extractor')}, "
                        f"{activation} and {optimizer.get('class')}: this rl loads ActorCriticPolicy, "
                        f"FlattenExtractor, {'/'.join(_ACTIVATIONS)} and Adam")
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


def policy_state(tensors: dict[str, Any]) -> dict[str, Any]:
    """The policy's state dict among a saved policy's tensors (its ``policy.*``)."""
    return {k.removeprefix("policy."): v for k, v in tensors.items() if k.startswith("policy.")}


def check_spaces(meta: dict[str, Any] | Any, observation_space: Any, action_space: Any, name: str,
                 fix: str = "start from a run of the same level") -> None:
    """Refuse a saved policy whose spaces are not an env's (as SB3's ``PPO.load`` does).

    Args:
        meta: the policy's JSON, or the loaded policy (:func:`policy_for`'s: its ``policy`` has
            the spaces).
        observation_space, action_space: the env's.
        name: what the policy came from (``"--init-from RUN"``), for the message.
        fix: what to do instead, for the message.

    Raises:
        UserError: naming ``name`` and both spaces.
    """
    for what, space in (("observation_space", observation_space), ("action_space", action_space)):
        own = _space(meta[what]) if isinstance(meta, dict) else getattr(meta.policy, what)
        if own != space:
            raise UserError(f"{name}: the policy's {what.replace('_', ' ')} {own} is not the env's {space}: {fix}")


def restore_optimizer(policy: Any, meta: dict[str, Any], tensors: dict[str, Any]) -> None:
    """Load the saved Adam state into ``policy.optimizer`` (as ``PPO.load`` does)."""
    state: dict[int, dict[str, Any]] = {}
    for key, value in tensors.items():
        if key.startswith("optimizer."):
            _, i, name = key.split(".", 2)
            state.setdefault(int(i), {})[name] = value
    groups = [{k: tuple(v) if k == "betas" else v for k, v in g.items()} for g in meta["optimizer"]["param_groups"]]
    policy.optimizer.load_state_dict({"state": state, "param_groups": groups})


class SavedPolicy:
    """A policy rebuilt from its safetensors and JSON, with SB3's ``predict``.

    Attributes:
        policy: the SB3 ``ActorCriticPolicy`` (CPU, eval mode).
        num_timesteps: the env steps it was trained for.
        meta: its JSON.
        path: its JSON's path.
        normalizer: the training's observation normalisation (None: none), applied by :meth:`predict`.
        action_power: the action curve it was trained through (:mod:`rl.vec.action_curve`; 1: none).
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


def _load_actor(meta: dict[str, Any], tensors: dict[str, Any], json_path: Path) -> Any:
    """A SAC or TQC policy with the saved actor (its critics untrained: only the actor acts)."""
    import torch

    kw = dict(meta.get("policy_kwargs") or {})
    activation = kw.pop("activation_fn", "ReLU")
    if meta.get("features_extractor") != "FlattenExtractor" or activation not in _ACTIVATIONS:
        raise UserError(f"{json_path}: a policy with {meta.get('features_extractor')} and {activation}: this rl "
                        f"loads FlattenExtractor and {'/'.join(_ACTIVATIONS)}")
    kw = {k: v for k, v in kw.items() if k in _ACTOR_KWARGS}
    if meta["policy_class"] == "SACPolicy":
        from stable_baselines3.sac.policies import SACPolicy as cls
        kw.pop("n_quantiles", None)
    else:
        try:
            from sb3_contrib.tqc.policies import TQCPolicy as cls
        except ImportError as exc:
            raise UserError(f"{json_path}: a TQC policy needs sb3-contrib (pip install sb3-contrib)") from exc
    try:
        policy = cls(_space(meta["observation_space"]), _space(meta["action_space"]), lambda _: 0.0,
                     activation_fn=getattr(torch.nn, activation), **kw)
        actor = {k.removeprefix("policy.actor."): v for k, v in tensors.items() if k.startswith("policy.actor.")}
        policy.actor.load_state_dict(actor)
    except (KeyError, TypeError, ValueError, RuntimeError) as exc:
        raise UserError(f"{json_path}: the weights do not fit the architecture it names ({exc})") from exc
    policy.set_training_mode(False)
    return policy


def load_policy(path: Path) -> SavedPolicy:
    """Rebuild a policy ``rl train`` saved (:func:`save_policy`), without unpickling.

    Args:
        path: the policy JSON, its safetensors, or the SB3 zip they lie beside.

    Raises:
        UserError: the files are missing, not this format, or do not fit the JSON.
    """
    from stable_baselines3.common.policies import ActorCriticPolicy

    meta, tensors = read_policy(path)
    json_path = policy_files(Path(path))[0]
    _check_normalization(meta, tensors, str(json_path))
    power = meta.get("action_power", 1.0)
    if not isinstance(power, (int, float)) or not 1.0 <= power <= 4.0:
        raise UserError(f"{json_path}: action_power {power!r} is not a number in [1, 4]")
    norm = meta.get("obs_normalization")
    if meta.get("policy_class") in _OFF_POLICY:
        policy = _load_actor(meta, tensors, json_path)
        normalizer = ObsNormalizer(norm, tensors) if norm is not None and norm["norm_obs"] else None
        return SavedPolicy(policy, meta, json_path, normalizer)
    try:
        policy = ActorCriticPolicy(_space(meta["observation_space"]), _space(meta["action_space"]),
                                   lambda _: 0.0, **_policy_kwargs(meta))
        policy.load_state_dict(policy_state(tensors))
    except (KeyError, TypeError, ValueError, RuntimeError) as exc:
        raise UserError(f"{json_path}: the weights do not fit the architecture it names ({exc})") from exc
    policy.set_training_mode(False)
    normalizer = ObsNormalizer(norm, tensors) if norm is not None and norm["norm_obs"] else None
    return SavedPolicy(policy, meta, json_path, normalizer)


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
