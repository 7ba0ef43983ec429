"""SHA-256 of a checkpoint's files, and the check of its weights against the hash its
``detector.json`` records.

A checkpoint's weights are checked, not labelled: :func:`vision.checkpoint.save_checkpoint`
records the SHA-256 of ``model.safetensors`` in ``detector.json`` (:data:`HASH_KEY`), every
load hashes the bytes it reads and :func:`check_weights` refuses other ones. What else a
checkpoint folder holds for its network (the ONNX export, the int8 network) is tied to that
hash by a record written beside it (:mod:`vision.onnx_backend`, :mod:`vision.openvino_backend`),
never by what the file says of itself. This module reads only files and JSON, so that the
runtimes' modules and :mod:`vision.runtime` use it without the checkpoint's config checks.
"""

from __future__ import annotations

import logging
from pathlib import Path

from armstrike import UserError, file_sha256, read_json

__all__ = ["CONFIG_NAME", "HASH_KEY", "WEIGHTS_NAME", "check_weights", "checkpoint_weights_sha256",
           "weights_sha256"]

log = logging.getLogger(__name__)
CONFIG_NAME = "detector.json"
"""A checkpoint folder's config (:mod:`vision.checkpoint`)."""
WEIGHTS_NAME = "model.safetensors"
"""The weights file's name inside a checkpoint folder."""
HASH_KEY = "weights_sha256"
"""The ``detector.json`` key holding the hex SHA-256 of the folder's ``model.safetensors``."""


def weights_sha256(path: Path) -> str:
    """Hex SHA-256 of a weights file's bytes (:class:`UserError` if it cannot be read); unchecked:
    :func:`checkpoint_weights_sha256` is a checkpoint's, checked against its ``detector.json``."""
    try:
        return file_sha256(path)
    except OSError as exc:
        raise UserError(f"{path}: cannot read the weights ({exc.strerror})") from exc


def check_weights(folder: Path, digest: str) -> str:
    """``digest``, the hash of checkpoint ``folder``'s weights file, if it is the one its
    ``detector.json`` records; returned unchecked where none is recorded (a checkpoint saved
    before checkpoints recorded it).

    Raises:
        UserError: one line naming the file and the fix, where ``detector.json`` records another hash.
    """
    doc = read_json(folder / CONFIG_NAME)
    recorded = doc.get(HASH_KEY) if isinstance(doc, dict) else None
    path = folder / WEIGHTS_NAME
    if recorded is None:
        log.debug("%s records no %s (a checkpoint saved before checkpoints did): %s not checked",
                  folder / CONFIG_NAME, HASH_KEY, path.name)
    elif recorded != digest:
        raise UserError(f"{path}: not the weights {CONFIG_NAME} was saved with (SHA-256 {digest[:12]}, recorded "
                        f"{str(recorded)[:12]}): restore the file from where the checkpoint came from, or train "
                        "again (python -m vision train)")
    return digest


def checkpoint_weights_sha256(folder: Path) -> str:
    """Hex SHA-256 of checkpoint ``folder``'s ``model.safetensors``, checked as :func:`check_weights` checks it.

    Raises:
        UserError: the file is missing or unreadable, or is not the weights it was saved with.
    """
    return check_weights(folder, weights_sha256(folder / WEIGHTS_NAME))
