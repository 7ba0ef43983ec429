"""Self-describing checkpoints: weights as safetensors, everything else as JSON.

A checkpoint folder holds ``model.safetensors`` and ``detector.json`` (classes,
input size, normalisation, camera model, ball radius and plane heights, the
training config and the training set's manifest hash). A training run's
``last/`` also holds ``train_state.safetensors`` (optimizer tensors, RNG state)
and ``train_state.json``. Nothing is ever unpickled.
"""

from __future__ import annotations

import shutil
from pathlib import Path
from typing import Any

import torch

from armstrike import UserError, atomic_path, read_json, write_json

__all__ = [
    "CHECKPOINT_FORMAT",
    "load_matching_state",
    "load_model_state",
    "load_train_state",
    "read_detector_config",
    "resolve_checkpoint",
    "save_checkpoint",
    "save_train_state",
]

CHECKPOINT_FORMAT = "armstrike-detector"
CHECKPOINT_VERSION = 1
CONFIG_NAME = "detector.json"
WEIGHTS_NAME = "model.safetensors"


def _write_json(path: Path, obj: Any) -> None:
    write_json(path, obj, indent=1, sort_keys=True)


def _save_tensors(path: Path, tensors: dict[str, torch.Tensor]) -> None:
    from safetensors.torch import save_file

    with atomic_path(path) as tmp:
        save_file({k: v.detach().cpu().contiguous() for k, v in tensors.items()}, str(tmp))


def _load_tensors(path: Path) -> dict[str, torch.Tensor]:
    from safetensors import SafetensorError
    from safetensors.torch import load_file

    if not path.exists():
        raise UserError(f"{path}: missing")
    try:
        return load_file(str(path))
    except (SafetensorError, OSError, ValueError) as exc:
        raise UserError(f"{path}: not a readable safetensors file ({exc})") from exc


def save_checkpoint(folder: Path, model: torch.nn.Module, config: dict[str, Any]) -> Path:
    """Write ``model``'s weights and ``config`` into ``folder`` (created); returns it."""
    folder.mkdir(parents=True, exist_ok=True)
    _save_tensors(folder / WEIGHTS_NAME, model.state_dict())
    doc = {"format": CHECKPOINT_FORMAT, "format_version": CHECKPOINT_VERSION, **config}
    _write_json(folder / CONFIG_NAME, doc)
    return folder


def copy_checkpoint(src: Path, dst: Path) -> None:
    """Copy the weights and config of checkpoint ``src`` to folder ``dst``."""
    dst.mkdir(parents=True, exist_ok=True)
    for name in (WEIGHTS_NAME, CONFIG_NAME):
        with atomic_path(dst / name) as tmp:
            shutil.copyfile(src / name, tmp)


def resolve_checkpoint(path: str | Path) -> Path:
    """A checkpoint folder, or a run folder (its ``best/``), to the checkpoint folder."""
    path = Path(path)
    for candidate in (path, path / "best", path / "last"):
        if (candidate / CONFIG_NAME).exists():
            return candidate
    raise UserError(f"{path}: no {CONFIG_NAME} here or in best/: pass a run or checkpoint folder")


def read_detector_config(folder: Path) -> dict[str, Any]:
    """``detector.json`` of checkpoint ``folder``, checked for format and version."""
    path = folder / CONFIG_NAME
    doc = read_json(path)
    if doc.get("format") != CHECKPOINT_FORMAT or doc.get("format_version") != CHECKPOINT_VERSION:
        raise UserError(f"{path}: not an {CHECKPOINT_FORMAT} v{CHECKPOINT_VERSION} config")
    return doc


def load_model_state(folder: Path, model: torch.nn.Module) -> None:
    """Load ``folder/model.safetensors`` into ``model`` (strict: names and shapes must match)."""
    path = folder / WEIGHTS_NAME
    state = _load_tensors(path)
    try:
        model.load_state_dict(state, strict=True)
    except RuntimeError as exc:
        first = str(exc).splitlines()[0]
        raise UserError(f"{path}: weights do not fit the network its config describes ({first})") from exc


def load_matching_state(folder: Path, model: torch.nn.Module) -> tuple[int, int]:
    """Load the tensors of ``folder/model.safetensors`` whose names and shapes ``model`` has
    (a shallower network from the full one: its encoder's stages); returns (loaded, model's)."""
    state = _load_tensors(folder / WEIGHTS_NAME)
    own = model.state_dict()
    match = {k: v for k, v in state.items() if k in own and own[k].shape == v.shape}
    model.load_state_dict(match, strict=False)
    return len(match), len(own)


def save_train_state(
    folder: Path, optimizer: torch.optim.Optimizer, scheduler: Any, state: dict[str, Any]
) -> None:
    """Optimizer tensors (and the torch RNG) as safetensors; groups, scheduler, ``state`` as JSON."""
    opt = optimizer.state_dict()
    tensors: dict[str, torch.Tensor] = {"rng.torch": torch.get_rng_state()}
    scalars: dict[str, dict[str, Any]] = {}
    for idx, entry in opt["state"].items():
        for key, value in entry.items():
            if torch.is_tensor(value):
                tensors[f"opt.{idx}.{key}"] = value
            else:
                scalars.setdefault(str(idx), {})[key] = value
    _save_tensors(folder / "train_state.safetensors", tensors)
    doc = {
        "param_groups": opt["param_groups"],
        "opt_scalars": scalars,
        "scheduler": scheduler.state_dict(),
        **state,
    }
    _write_json(folder / "train_state.json", doc)


def load_train_state(folder: Path, optimizer: torch.optim.Optimizer, scheduler: Any) -> dict[str, Any]:
    """Restore what :func:`save_train_state` wrote; returns its ``state`` dict."""
    path = folder / "train_state.json"
    doc = read_json(path, "this run has no resumable state")
    tensors = _load_tensors(folder / "train_state.safetensors")
    state: dict[int, dict[str, Any]] = {}
    for name, value in tensors.items():
        if name.startswith("opt."):
            _, idx, key = name.split(".", 2)
            state.setdefault(int(idx), {})[key] = value
    for idx, entry in doc.pop("opt_scalars").items():
        state.setdefault(int(idx), {}).update(entry)
    optimizer.load_state_dict({"state": state, "param_groups": doc.pop("param_groups")})
    scheduler.load_state_dict(doc.pop("scheduler"))
    torch.set_rng_state(tensors["rng.torch"])
    return doc
