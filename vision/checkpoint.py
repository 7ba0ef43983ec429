"""Self-describing checkpoints: weights as safetensors, everything else as JSON.

A checkpoint folder holds ``model.safetensors`` and ``detector.json`` (classes,
input size, normalisation, camera model, ball radius and plane heights, the
training config and the training set's manifest hash, and the weights file's SHA-256,
``weights_sha256``), written as a unit. A training run's ``last/`` also holds
``train_state.safetensors`` (optimizer tensors, RNG state) and ``train_state.json``.
Nothing is ever unpickled.

Weights are checked, not labelled (:mod:`vision.hashing`): :func:`load_model_state` and
:func:`load_matching_state` hash the bytes they read and refuse weights that are not the
ones ``detector.json`` was saved with, in one line. A checkpoint saved before checkpoints
recorded the hash loads unchecked.
"""

from __future__ import annotations

import hashlib
import math
import shutil
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path
from typing import Any

import torch

from armstrike import (
    UserError,
    atomic_files,
    atomic_path,
    check_at_least,
    check_range,
    read_json,
    write_json,
)
from vision.config import ENCODERS
from vision.hashing import (
    CONFIG_NAME,
    HASH_KEY,
    WEIGHTS_NAME,
    check_weights,
    checkpoint_weights_sha256,
)

__all__ = [
    "CHECKPOINT_FORMAT",
    "GEOMETRY_FIELDS",
    "Checkpoint",
    "check_detector_config",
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
GEOMETRY_FIELDS = ("ball_radius_m", "ball_centre_z_world", "bucket_rim_z_world", "bucket_outer_half_extent_m",
                   "bucket_height_m")
"""The scene's figures the detector's geometry reads from ``detector.json`` (metres, world)."""
_POSITIVE = ("ball_radius_m", "bucket_outer_half_extent_m", "bucket_height_m")
_REWRITE = "train or copy the checkpoint again (python -m vision train)"
_HEX = frozenset("0123456789abcdef")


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


def _read_weights(folder: Path) -> tuple[dict[str, torch.Tensor], str]:
    """The tensors of ``folder``'s weights file and the SHA-256 of the bytes they came from,
    checked against ``detector.json``'s (the file is read once: what is hashed is what loads)."""
    from safetensors import SafetensorError
    from safetensors.torch import load

    path = folder / WEIGHTS_NAME
    try:
        data = path.read_bytes()
    except FileNotFoundError as exc:
        raise UserError(f"{path}: missing") from exc
    except OSError as exc:
        raise UserError(f"{path}: cannot read the weights ({exc.strerror})") from exc
    digest = check_weights(folder, hashlib.sha256(data).hexdigest())
    try:
        return load(data), digest
    except (SafetensorError, ValueError) as exc:
        raise UserError(f"{path}: not a readable safetensors file ({exc})") from exc


def save_checkpoint(folder: Path, model: torch.nn.Module, config: dict[str, Any]) -> Path:
    """Write ``model``'s weights and ``config`` (with the weights' SHA-256) into ``folder``
    (created) as a unit, ``detector.json`` last; returns ``folder``."""
    from safetensors.torch import save

    folder.mkdir(parents=True, exist_ok=True)
    data = save({k: v.detach().cpu().contiguous() for k, v in model.state_dict().items()})
    doc = {**config, "format": CHECKPOINT_FORMAT, "format_version": CHECKPOINT_VERSION,
           HASH_KEY: hashlib.sha256(data).hexdigest()}
    with atomic_files(folder / WEIGHTS_NAME, folder / CONFIG_NAME) as tmp:
        (tmp / WEIGHTS_NAME).write_bytes(data)
        _write_json(tmp / CONFIG_NAME, doc)
    return folder


def copy_checkpoint(src: Path, dst: Path) -> None:
    """Copy the weights and config of checkpoint ``src`` to folder ``dst``, as a unit."""
    dst.mkdir(parents=True, exist_ok=True)
    with atomic_files(dst / WEIGHTS_NAME, dst / CONFIG_NAME) as tmp:
        for name in (WEIGHTS_NAME, CONFIG_NAME):
            shutil.copyfile(src / name, tmp / name)


def resolve_checkpoint(path: str | Path) -> Path:
    """A checkpoint folder, or a run folder (its ``best/``), to the checkpoint folder."""
    path = Path(path)
    for candidate in (path, path / "best", path / "last"):
        if (candidate / CONFIG_NAME).exists():
            return candidate
    raise UserError(f"{path}: no {CONFIG_NAME} here or in best/: pass a run or checkpoint folder")


def read_detector_config(folder: Path) -> dict[str, Any]:
    """``detector.json`` of checkpoint ``folder``, checked for format and version, and each
    value it holds for range (:func:`check_detector_config` with ``require=False``)."""
    path = folder / CONFIG_NAME
    doc = read_json(path)
    if not isinstance(doc, dict) or doc.get("format") != CHECKPOINT_FORMAT or doc.get("format_version") != CHECKPOINT_VERSION:
        raise UserError(f"{path}: not an {CHECKPOINT_FORMAT} v{CHECKPOINT_VERSION} config")
    check_detector_config(doc, path, require=False)
    return doc


@dataclass(frozen=True)
class Checkpoint:
    """A checkpoint folder opened once: where it is, its ``detector.json`` read and checked, and
    (on first use) its weights' hash checked against it. It is a path (``os.fspath`` gives the
    folder) and prints as what the user gave, so that it passes wherever a checkpoint's path
    goes; it pickles with what it has read, so that the processes it is sent to read nothing
    again but the weights they load (:func:`load_model_state` hashes those bytes anew).

    Attributes:
        given: the path as the user gave it (a checkpoint or run folder).
        folder: the checkpoint folder (:func:`resolve_checkpoint`).
        config: its ``detector.json`` (:func:`read_detector_config`).
    """

    given: str | Path
    folder: Path
    config: dict[str, Any] = field(compare=False, repr=False)

    @classmethod
    def open(cls, path: str | Path | Checkpoint) -> Checkpoint:
        """``path`` itself if it is opened already, else the checkpoint of a checkpoint or run folder.

        Raises:
            UserError: no checkpoint there, or its ``detector.json`` is not one.
        """
        if isinstance(path, Checkpoint):
            return path
        folder = resolve_checkpoint(path)
        return cls(path, folder, read_detector_config(folder))

    @cached_property
    def weights_sha256(self) -> str:
        """Hex SHA-256 of ``model.safetensors``, checked against ``detector.json``'s (hashed once
        per object: :func:`vision.hashing.checkpoint_weights_sha256`)."""
        return checkpoint_weights_sha256(self.folder)

    def __fspath__(self) -> str:
        return str(self.folder)

    def __str__(self) -> str:
        return str(self.given)


def _short(value: Any, limit: int = 60) -> str:
    """``repr(value)``, cut to ``limit`` characters (a message stays one short line)."""
    text = repr(value)
    return text if len(text) <= limit else text[:limit - 3] + "..."


def _matrix(name: str, value: Any, shape: tuple[int, int]) -> None:
    rows = value if isinstance(value, list) else None
    if (rows is None or len(rows) != shape[0]
            or not all(isinstance(r, list) and len(r) == shape[1] for r in rows)
            or not all(isinstance(x, int | float) and not isinstance(x, bool) and math.isfinite(x)
                       for r in rows for x in r)):
        raise UserError(f"{name}: not a {shape[0]}x{shape[1]} matrix of finite numbers; {_REWRITE}")


def check_detector_config(doc: dict[str, Any], path: Path, require: bool = True) -> None:
    """Range-check the values of a ``detector.json`` that the Detector uses.

    The network's input size (two sides, multiples of 32), the camera (``K`` 3x3 and
    ``T_cam_world`` 4x4 of finite numbers, width and height of at least one pixel), the
    normalisation (three finite means, three positive standard deviations), the classes
    (a list of ``{"id", "name"}`` objects), the encoder depth (3 to 5) and the scene's figures (:data:`GEOMETRY_FIELDS`: finite; radius and
    bucket sizes positive), and the weights' SHA-256 where it is recorded (64 hex digits).

    Args:
        doc: the parsed file.
        path: the file, for the messages.
        require: every one of them must be there (what :meth:`vision.Detector.load` needs);
            False checks only those present (a checkpoint's looks are read without them).

    Raises:
        UserError: naming the file, the field and the range.
    """
    def present(key: str) -> bool:
        if key in doc:
            return True
        if require:
            raise UserError(f"{path}: no {key}; {_REWRITE}")
        return False

    if present("input_size"):
        size = doc["input_size"]
        if not isinstance(size, list) or len(size) != 2:
            raise UserError(f"{path}: input_size {size!r} is not [width, height]; {_REWRITE}")
        for side in size:
            check_at_least(f"{path}: input_size", side, 32, hint=_REWRITE)
            if side % 32:
                raise UserError(f"{path}: input_size {size}: sides must be multiples of 32; {_REWRITE}")
    if present("camera"):
        cam = doc["camera"]
        if not isinstance(cam, dict):
            raise UserError(f"{path}: camera is not an object; {_REWRITE}")
        _matrix(f"{path}: camera.K", cam.get("K"), (3, 3))
        _matrix(f"{path}: camera.T_cam_world", cam.get("T_cam_world"), (4, 4))
        for key in ("width", "height"):
            check_at_least(f"{path}: camera.{key}", cam.get(key), 1, hint=_REWRITE)
    if present("normalisation"):
        norm = doc["normalisation"]
        mean, std = (norm.get(k) if isinstance(norm, dict) else None for k in ("mean", "std"))
        if not (isinstance(mean, list) and isinstance(std, list) and len(mean) == len(std) == 3):
            raise UserError(f"{path}: normalisation needs three means and three stds; {_REWRITE}")
        for m, sd in zip(mean, std, strict=True):
            check_range(f"{path}: normalisation.mean", m, hint=_REWRITE)
            check_range(f"{path}: normalisation.std", sd, 0.0, low_open=True, hint=_REWRITE)
    if "classes" in doc:
        classes = doc["classes"]
        if not (isinstance(classes, list) and all(
                isinstance(c, dict) and isinstance(c.get("name"), str) and isinstance(c.get("id"), int)
                and not isinstance(c.get("id"), bool) for c in classes)):
            raise UserError(f"{path}: classes {_short(classes)}: must be a list of {{\"id\": N, \"name\": NAME}} "
                            f"objects; {_REWRITE}")
    if "encoder" in doc and doc["encoder"] not in ENCODERS:
        raise UserError(f"{path}: encoder {doc['encoder']!r}: use one of {', '.join(ENCODERS)}; {_REWRITE}")
    widths = doc.get("decoder_channels")
    if widths is not None and not (isinstance(widths, list) and len(widths) == doc.get("encoder_depth", 5)
                                   and all(isinstance(w, int) and w >= 1 for w in widths)):
        raise UserError(f"{path}: decoder_channels {widths!r}: one positive width per encoder stage; {_REWRITE}")
    if "encoder_depth" in doc and doc["encoder_depth"] not in (3, 4, 5):
        raise UserError(f"{path}: encoder_depth {doc['encoder_depth']!r}: use 3, 4 or 5; {_REWRITE}")
    for key in GEOMETRY_FIELDS:
        if present(key):
            check_range(f"{path}: {key}", doc[key], 0.0 if key in _POSITIVE else None, low_open=True, hint=_REWRITE)
    digest = doc.get(HASH_KEY)
    if digest is not None and not (isinstance(digest, str) and len(digest) == 64 and set(digest) <= _HEX):
        raise UserError(f"{path}: {HASH_KEY} {_short(digest)}: not a SHA-256 (64 lowercase hex digits); {_REWRITE}")


def load_model_state(folder: Path, model: torch.nn.Module) -> str:
    """Load ``folder/model.safetensors`` into ``model`` (strict: names and shapes must match),
    its bytes checked against ``detector.json``'s hash; returns their hex SHA-256.

    Raises:
        UserError: the file is missing, unreadable, not the weights the checkpoint was saved
            with, or not of the network.
    """
    path = folder / WEIGHTS_NAME
    state, digest = _read_weights(folder)
    try:
        model.load_state_dict(state, strict=True)
    except RuntimeError as exc:
        first = str(exc).splitlines()[0]
        raise UserError(f"{path}: weights do not fit the network its config describes ({first})") from exc
    return digest


def load_matching_state(folder: Path, model: torch.nn.Module) -> tuple[int, int]:
    """Load the tensors of ``folder/model.safetensors`` whose names and shapes ``model`` has
    (a shallower network from the full one: its encoder's stages), and the first classes of an
    output layer that has more of them (a network with the obstacle class from one without:
    the segmentation head's rows of the shared classes; the new rows keep their initialisation);
    returns (loaded, model's). The file is checked as :func:`load_model_state` checks it."""
    state, _ = _read_weights(folder)
    own = model.state_dict()
    match = {k: v for k, v in state.items() if k in own and own[k].shape == v.shape}
    for k, v in state.items():
        if k.startswith("segmentation_head.") and k in own and k not in match and v.ndim == own[k].ndim \
                and v.shape[0] < own[k].shape[0] and v.shape[1:] == own[k].shape[1:]:
            match[k] = torch.cat([v.to(own[k].dtype), own[k][v.shape[0]:]])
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
