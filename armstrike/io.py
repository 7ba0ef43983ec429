"""Atomic file writes: a temporary file in the same folder, then one rename.

A reader (or a resumed job) sees the old file or the new one, never half of one; a
crash leaves at most a hidden ``.NAME.*.tmp*`` file behind, and the old file intact.
:func:`atomic_files` writes a set of files as a unit (a checkpoint): all of them in a
temporary folder, then renamed into place, the one a reader looks for last.
"""

from __future__ import annotations

import contextlib
import json
import os
import shutil
import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import Any

__all__ = ["atomic_files", "atomic_path", "atomic_write", "write_json"]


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
    except BaseException:
        with contextlib.suppress(OSError):
            tmp.unlink()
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
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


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
