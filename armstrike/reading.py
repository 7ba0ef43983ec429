"""Reading what a folder's own files point to: paths that stay inside it, PNGs that decode.

A dataset's manifest, its shards' ``SHA256SUMS`` and its metadata lines name the dataset's
other files by relative path. A reader follows such a path only through :func:`inside`,
which refuses an absolute path, a ``..`` and a symbolic link that leads out of the folder,
with one :class:`~armstrike.UserError` line naming the file (and line) that holds it: a
dataset someone sent must not make ``validate`` or a benchmark open files elsewhere.
"""

from __future__ import annotations

import json
import os
from pathlib import Path, PurePosixPath, PureWindowsPath
from typing import Any

from armstrike.cli import UserError

__all__ = ["inside", "read_jsonl", "read_png"]


def inside(root: str | os.PathLike[str], relpath: Any, where: str) -> Path:
    """``root / relpath``, if ``relpath`` is a relative path that stays inside ``root``.

    Args:
        root: the folder (a dataset's).
        relpath: the path as read from a file: a string, relative to ``root``, with ``/``
            between its parts.
        where: the file and line (or field) it was read from, for the message:
            ``"D/shards/00000/meta.jsonl:3"``, ``"D/dataset.json: shards[2].meta"``.

    Returns:
        The path under ``root`` (not resolved: messages show it as the dataset names it).

    Raises:
        UserError: ``relpath`` is not a string, is empty, absolute, has a ``..`` part, or
            resolves (following symbolic links) outside ``root``.
    """
    root = Path(root)
    if not isinstance(relpath, str) or not relpath or "\x00" in relpath:
        raise UserError(f"{where}: path {relpath!r} is not a relative file path: render the dataset again")
    posix, windows = PurePosixPath(relpath), PureWindowsPath(relpath)
    if posix.is_absolute() or windows.is_absolute() or windows.drive or ".." in posix.parts or ".." in windows.parts:
        raise UserError(f"{where}: path {relpath!r} leads outside {root} (absolute or with '..'): "
                        "a dataset names only its own files; render it again")
    path = root / posix
    try:
        resolved, base = path.resolve(), root.resolve()
    except (OSError, RuntimeError) as exc:  # a symbolic-link loop
        raise UserError(f"{where}: path {relpath!r} cannot be resolved ({exc})") from exc
    if not resolved.is_relative_to(base):
        raise UserError(f"{where}: path {relpath!r} is a link to {resolved}, outside {root}: "
                        "a dataset names only its own files; render it again")
    return path


def read_png(path: str | os.PathLike[str], flags: int | None = None, hint: str = "render the dataset again") -> Any:
    """The image in ``path`` as :func:`cv2.imread` decodes it (``flags``; default unchanged).

    Raises:
        UserError: the file is missing, empty or does not decode, naming it and ``hint``.
    """
    import cv2

    path = Path(path)
    if not path.is_file():
        raise UserError(f"{path}: missing: {hint}")
    if path.stat().st_size == 0:  # before OpenCV, which would print a warning of its own
        raise UserError(f"{path}: empty (0 bytes), not a readable PNG: {hint}")
    image = cv2.imread(str(path), cv2.IMREAD_UNCHANGED if flags is None else flags)
    if image is None:
        raise UserError(f"{path}: not a readable PNG (truncated or corrupt): {hint}")
    return image


def read_jsonl(path: str | os.PathLike[str], hint: str = "render the dataset again") -> list[dict[str, Any]]:
    """The JSON objects of a JSON-lines file, one a line.

    Raises:
        UserError: the file is missing or unreadable, or a line is not a JSON object: one line
            naming the file (and the line), ending in ``hint``.
    """
    path = Path(path)
    try:
        lines = path.read_text().splitlines()
    except FileNotFoundError as exc:
        raise UserError(f"{path}: missing: {hint}") from exc
    except (OSError, UnicodeDecodeError) as exc:
        raise UserError(f"{path}: unreadable ({exc}): {hint}") from exc
    rows = []
    for n, line in enumerate(lines, 1):
        try:
            row = json.loads(line)
        except json.JSONDecodeError as exc:
            raise UserError(f"{path}:{n}: not valid JSON (truncated or corrupt): {hint}") from exc
        if not isinstance(row, dict):
            raise UserError(f"{path}:{n}: not a JSON object (corrupt): {hint}")
        rows.append(row)
    return rows
