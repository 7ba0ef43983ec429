"""Atomic file writes: a temporary file in the same folder, then one rename.

A reader (or a resumed job) sees the old file or the new one, never half of one; a
crash leaves at most a hidden ``.NAME.*.tmp*`` file behind, and the old file intact.
:func:`atomic_files` writes a set of files as a unit (a checkpoint): all of them in a
temporary folder, then renamed into place, the one a reader looks for last. The temporaries
that a killed writer left (it cannot remove them itself) are its folder's next writer's to
remove, under the folder's lock: :func:`remove_temporaries` knows them by their names.
A write that fails names the file it was for (the ``filename`` of its ``OSError``), not its
temporary, so that a full disk's line (:mod:`armstrike.disk`) says which file it was.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import logging
import os
import re
import shutil
import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import Any

__all__ = ["atomic_files", "atomic_path", "atomic_write", "file_sha256", "is_temporary", "remove_temporaries",
           "write_json"]

log = logging.getLogger(__name__)
_TEMPORARY = re.compile(r"\..*\.[a-z0-9_]{8}\.tmp(\.[^./]+)?")
"""The names of this module's temporaries: ``.STEM.XXXXXXXX.tmp`` (a unit's folder) and
``.STEM.XXXXXXXX.tmp.SUFFIX`` (a file's), XXXXXXXX being :mod:`tempfile`'s random part."""


def _name_target(exc: BaseException, tmp: Path, targets: list[Path]) -> None:
    """Have an ``OSError`` that names the temporary ``tmp`` (or a file in it), or no file, name
    the file it was written for: the target of the same name, else the last of ``targets``."""
    if not isinstance(exc, OSError):
        return
    name = Path(os.fsdecode(exc.filename)) if exc.filename is not None else None
    if name is not None and name != tmp and name.parent != tmp:
        return
    exc.filename = str(next((t for t in targets if name is not None and t.name == name.name), targets[-1]))


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike[str]) -> Iterator[Path]:
    """A temporary path beside ``path`` to write to; renamed onto ``path`` when the block ends.

    The temporary name keeps ``path``'s suffix (``.png``, ``.zip``, ...), so writers that
    pick the format from the name still work. If the block raises, the temporary file is
    removed and ``path`` is left as it was.

    Example::

        with atomic_path(out / "model.zip") as tmp:
            model.save(tmp)
    """
    path = Path(path)
    fd, name = tempfile.mkstemp(dir=path.parent, prefix=f".{path.stem}.", suffix=f".tmp{path.suffix}")
    os.close(fd)
    tmp = Path(name)
    try:
        yield tmp
        os.chmod(tmp, _mode_for(path))  # mkstemp's 0600 is for the temporary name only
        os.replace(tmp, path)
    except BaseException as exc:
        with contextlib.suppress(OSError):
            tmp.unlink()
        _name_target(exc, tmp, [path])
        raise


@contextlib.contextmanager
def atomic_files(*paths: str | os.PathLike[str]) -> Iterator[Path]:
    """A temporary folder to write the files of ``paths`` into, each under its own name; when the
    block ends they are renamed onto ``paths`` in their order, so that the last one (the file a
    reader looks for) is there only once the others are.

    The last path is removed first where it exists: a crash between the renames leaves it absent,
    never beside another unit's files. If the block raises, the folder goes and ``paths`` are left
    as they were. The folder (a hidden ``.NAME.*.tmp``) lies beside the last path: every path
    must be on its file system, and their names must differ.

    Example::

        with atomic_files(ckpt.with_suffix(".json"), ckpt) as tmp:
            model.save(tmp / ckpt.name)
            write_json(tmp / ckpt.with_suffix(".json").name, meta)
    """
    paths_ = [Path(p) for p in paths]
    last = paths_[-1]
    tmp = Path(tempfile.mkdtemp(dir=last.parent, prefix=f".{last.stem}.", suffix=".tmp"))
    try:
        yield tmp
        last.unlink(missing_ok=True)
        for path in paths_:
            os.replace(tmp / path.name, path)
    except BaseException as exc:
        _name_target(exc, tmp, paths_)
        raise
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


def is_temporary(name: str) -> bool:
    """Whether ``name`` is that of a temporary of :func:`atomic_path` or :func:`atomic_files`."""
    return _TEMPORARY.fullmatch(name) is not None


def remove_temporaries(folder: str | os.PathLike[str], recursive: bool = True) -> list[Path]:
    """Remove the temporaries (:func:`is_temporary`) that writers killed mid-write left in
    ``folder`` (and, with ``recursive``, in the folders below it); say so in one log line.

    Call it holding the folder's lock (:func:`armstrike.output_lock`), before writing: a
    temporary there then belongs to no live writer. A killed writer's unit (a checkpoint's
    temporary folder) would otherwise stay forever, taking its space.

    Returns:
        The temporaries removed.
    """
    folder = Path(folder)
    found: list[Path] = []
    for root, dirs, files in os.walk(folder) if recursive else [next(os.walk(folder), (folder, [], []))]:
        found += [Path(root) / d for d in dirs if is_temporary(d)]
        found += [Path(root) / f for f in files if is_temporary(f)]
        dirs[:] = [d for d in dirs if not is_temporary(d)]
    for path in found:
        if path.is_dir() and not path.is_symlink():
            shutil.rmtree(path, ignore_errors=True)
        else:
            path.unlink(missing_ok=True)
    if found:
        shown = ", ".join(p.relative_to(folder).as_posix() for p in found[:3]) + (" ..." if len(found) > 3 else "")
        log.warning("%s: removed %d temporar%s that a killed writer left (%s)", folder, len(found),
                    "y" if len(found) == 1 else "ies", shown)
    return found


def _mode_for(path: Path) -> int:
    """The mode a new file at ``path`` gets: the file's own where it exists, else 0666 less the
    umask, as ``open`` would make it."""
    try:
        return path.stat().st_mode & 0o7777
    except OSError:
        mask = os.umask(0)
        os.umask(mask)
        return 0o666 & ~mask


def atomic_write(path: str | os.PathLike[str], data: str | bytes) -> None:
    """Write ``data`` (text as UTF-8, or bytes) to ``path`` atomically."""
    with atomic_path(path) as tmp:
        if isinstance(data, bytes):
            tmp.write_bytes(data)
        else:
            tmp.write_text(data, encoding="utf-8")


def write_json(path: str | os.PathLike[str], obj: Any, **dumps: Any) -> None:
    """Write ``json.dumps(obj, **dumps)`` plus a newline to ``path`` atomically."""
    atomic_write(path, json.dumps(obj, **dumps) + "\n")


def file_sha256(path: str | os.PathLike[str]) -> str:
    """Hex SHA-256 of a file's bytes, read in blocks (``OSError`` if it cannot be read): the one
    hash of datasets' files, checkpoints' weights and policies' safetensors."""
    digest = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()
