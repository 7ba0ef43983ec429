"""A writer refuses a folder it did not make: the check a run's writer makes before its first ``mkdir``.

``rl train`` and ``vision train`` start a new run only in a new or empty ``--out``
(:func:`check_new_run`); a folder that holds one of their runs takes ``--resume`` (go on with
it) or ``--overwrite`` (:func:`clear_run` empties it, once the writer holds its lock, so that no
file of the old run mixes with the new one's); a folder that holds anything else is refused
either way. ``datagen bench`` reads :func:`folder_contents` itself (it never resumes).
The folder's lock file (:data:`armstrike.LOCK_NAME`) counts as nothing: a live writer's
lock is :func:`armstrike.output_lock`'s to refuse.
"""

from __future__ import annotations

import os
import shutil
from collections.abc import Callable, Iterable
from pathlib import Path

from armstrike.cli import UserError
from armstrike.lock import LOCK_NAME

__all__ = ["check_new_run", "clear_run", "folder_contents"]


def folder_contents(folder: str | os.PathLike[str]) -> list[str]:
    """The sorted names in ``folder`` other than its lock file; none where it does not exist.

    Raises:
        UserError: ``folder`` is a file, or cannot be listed.
    """
    folder = Path(folder)
    if not folder.exists() and not folder.is_symlink():
        return []
    if not folder.is_dir():
        raise UserError(f"{folder} is a file, not a folder: choose another --out")
    try:
        return sorted(p.name for p in folder.iterdir() if p.name != LOCK_NAME)
    except OSError as exc:
        raise UserError(f"cannot read {folder}: {exc.strerror}; choose another --out") from exc


def _shown(names: list[str]) -> str:
    return ", ".join(names[:4]) + (" ..." if len(names) > 4 else "")


def check_new_run(out: str | os.PathLike[str], command: str, is_run: Callable[[Path], bool], *,
                  overwrite: bool, inputs: Iterable[tuple[str, str | os.PathLike[str] | None]] = ()) -> bool:
    """Whether ``command`` may start a new run in ``out``, and whether an old run is to be cleared.

    Args:
        out: the run folder asked for (``--out``).
        command: the writer, for the message (``"rl train"``).
        is_run: whether a non-empty folder holds a run of ``command`` (its ``config.json``).
        overwrite: ``--overwrite`` was given: an old run of ``command`` may be replaced.
        inputs: (option, path) of each file or folder the run reads (``("--init-from", P)``); with
            ``overwrite``, none may lie inside ``out``, which the clearing would delete.

    Returns:
        False: ``out`` is absent or empty (its lock aside). True: it holds a run of
        ``command`` that ``overwrite`` replaces; the caller clears it with :func:`clear_run`
        once it holds the folder's lock.

    Raises:
        UserError: one line naming the folder and what to pass (``--resume``, ``--overwrite``
            or another ``--out``).
    """
    out = Path(out)
    names = folder_contents(out)
    if not names:
        return False
    if not is_run(out):
        raise UserError(f"{out} is not empty ({_shown(names)}) and holds no run of {command}: choose a new or "
                        f"empty --out (--overwrite replaces only a run of {command})")
    if not overwrite:
        raise UserError(f"{out} holds a run of {command} already ({_shown(names)}): pass --resume {out} to go on "
                        f"with it, or --overwrite to delete it and start this one (or choose another --out)")
    base = out.resolve()
    for option, path in inputs:
        if path is not None and Path(path).exists() and Path(path).resolve().is_relative_to(base):
            raise UserError(f"{option} {path} lies inside --out {out}, which --overwrite would delete first: "
                            "choose another --out, or copy it out of the folder")
    return True


def clear_run(out: str | os.PathLike[str]) -> None:
    """Delete everything in ``out`` but its lock file: the old run that ``--overwrite`` replaces
    (call it holding the folder's lock, after :func:`check_new_run` said so)."""
    out = Path(out)
    for name in folder_contents(out):
        path = out / name
        if path.is_dir() and not path.is_symlink():
            shutil.rmtree(path)
        else:
            path.unlink()
