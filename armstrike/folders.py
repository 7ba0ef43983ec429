"""A writer refuses a folder it did not make: the check a run's writer makes before its first ``mkdir``.

``rl train`` and ``vision train`` start a new run only in a new or empty ``--out``
(:func:`check_new_run`); a folder that holds one of their runs takes ``--resume`` (go on with
it) or ``--overwrite`` (:func:`clear_run` empties it, once the writer holds its lock, so that no
file of the old run mixes with the new one's); a folder that holds anything else is refused
either way. ``datagen benchmark`` reads :func:`folder_contents` itself (it never resumes).
The folder's lock file (:data:`armstrike.LOCK_NAME`) counts as nothing: a live writer's
lock is :func:`armstrike.output_lock`'s to refuse; nor do the temporaries a killed writer left
(:func:`armstrike.is_temporary`), which the next writer removes (:func:`armstrike.remove_temporaries`).

A command that writes its results only after its work (``rl evaluate``, ``vision benchmark``,
``rl fit-noise``, ``datagen preview``, ...) calls :func:`probe_out` before the first episode or
frame: an ``--out`` that is a file, or that cannot be written, is refused then, in one line, and
nothing is made (the writer makes the folder when it writes).
"""

from __future__ import annotations

import os
import shutil
import tempfile
from collections.abc import Callable, Iterable
from pathlib import Path

from armstrike.cli import UserError
from armstrike.io import is_temporary
from armstrike.lock import LOCK_NAME

__all__ = ["check_new_run", "clear_run", "folder_contents", "probe_out"]


def folder_contents(folder: str | os.PathLike[str]) -> list[str]:
    """The sorted names in ``folder`` other than its lock file and the temporaries of a killed
    writer (:func:`armstrike.is_temporary`); none where it does not exist.

    Raises:
        UserError: ``folder`` is a file, or cannot be listed.
    """
    folder = Path(folder)
    if not folder.exists() and not folder.is_symlink():
        return []
    if not folder.is_dir():
        raise UserError(f"{folder} is a file, not a folder: choose another --out")
    try:
        return sorted(p.name for p in folder.iterdir() if p.name != LOCK_NAME and not is_temporary(p.name))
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


def probe_out(path: str | os.PathLike[str], option: str = "--out", *, file: bool = False) -> Path:
    """Refuse, before any work, an output folder ``path`` (or, with ``file``, an output file
    ``path``) that the work's results could not be written to; make nothing.

    The folder, or the nearest of its parents that exists, must be a folder in which a file can
    be created (a temporary one is made and removed there). Nothing else is left on disk: a check
    that refuses the command after this one leaves no folder behind, and the writer makes the
    folder when it writes.

    Args:
        path: the output folder (``--out``), or the output file with ``file``.
        option: the option that named it, for the message.
        file: ``path`` is a file to be written (it may not be a folder).

    Returns:
        ``path``, as a :class:`~pathlib.Path`.

    Raises:
        UserError: one line naming ``path``: it (or a folder on its way) is a file, it is a
            folder where a file is to go, or its folder cannot be written (the OS's reason).
    """
    path = Path(path)
    folder = path.parent if file else path
    if file and path.is_dir():
        raise UserError(f"{option} {path} is a folder: give the path of a file to write")
    there = next((p for p in (folder, *folder.parents) if p.exists() or p.is_symlink()), Path.cwd())
    if not there.is_dir():
        where = f"{path} is a file" if there == path else f"{path}: {there} is a file"
        raise UserError(f"{option} {where}, not a folder: choose another {option}")
    try:
        fd, name = tempfile.mkstemp(dir=there, prefix=".probe.", suffix=".tmp")
        os.close(fd)
        os.unlink(name)
    except OSError as exc:
        raise UserError(f"{option} {path}: cannot write to {there} ({exc.strerror}): choose another {option}, "
                        "or make it writable") from exc
    return path
