"""Atomic file writes: a temporary file in the same folder, then one rename.

A reader (or a resumed job) sees the old file or the new one, never half of one; a
crash leaves at most a hidden ``.NAME.*.tmp*`` file behind, and the old file intact.
"""

from __future__ import annotations

import contextlib
import json
import os
import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import Any

__all__ = ["atomic_path", "atomic_write", "write_json"]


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
