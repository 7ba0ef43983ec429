"""A full disk as one error line: the folder, its free space, and how to go on.

Every writer that fills a folder for long (``rl train``, ``vision train``, ``datagen render``)
runs its writes under :func:`disk_full_is_one_line`: a write that finds the disk or the quota
full (``ENOSPC``, ``EDQUOT``, or a library's error caused by one) becomes one
:class:`~armstrike.UserError` line naming the folder, the space left on its device, the file
where the write said which, and what to do once space is freed. What the writer had written
whole before (checkpoints, finished shards) stays as it was, so that the command goes on from it.
"""

from __future__ import annotations

import contextlib
import errno
import os
import shutil
from collections.abc import Callable, Iterator
from pathlib import Path

from armstrike.cli import UserError

__all__ = ["disk_full_error", "disk_full_is_one_line", "is_disk_full"]

_FULL = (errno.ENOSPC, errno.EDQUOT)


def _full_oserror(exc: BaseException | None) -> OSError | None:
    """The error of a full disk in ``exc`` or what caused it (torch and safetensors wrap the
    OSError), or None."""
    seen: set[int] = set()
    while exc is not None and id(exc) not in seen:
        seen.add(id(exc))
        if isinstance(exc, OSError) and exc.errno in _FULL:
            return exc
        if "No space left on device" in str(exc) or "Disk quota exceeded" in str(exc):
            return exc if isinstance(exc, OSError) else OSError(errno.ENOSPC, str(exc))
        exc = exc.__cause__ or exc.__context__
    return None


def is_disk_full(exc: BaseException | None) -> bool:
    """Whether ``exc`` (or what caused it) says that the disk or the quota is full."""
    return _full_oserror(exc) is not None


def _free_mb(folder: Path) -> str:
    """The space left on the device of ``folder`` (or of its nearest parent that exists), in MB."""
    there = next((p for p in (folder, *folder.parents) if p.exists()), Path.cwd())
    try:
        return f"{shutil.disk_usage(there).free / 1e6:,.0f} MB free"
    except OSError:
        return "free space unknown"


def disk_full_error(folder: str | os.PathLike[str], what: str | None, then: str) -> UserError:
    """The one line of a full disk: ``no space left on the device of FOLDER (N MB free) to write
    WHAT: THEN``.

    Args:
        folder: the folder being written.
        what: the file (or checkpoint) whose write failed, as the reader knows it; None leaves it out.
        then: what was kept and how to go on once space is freed (``free some space, then ...``).
    """
    folder = Path(folder)
    to = f" to write {what}" if what else ""
    return UserError(f"no space left on the device of {folder} ({_free_mb(folder)}){to}: {then}")


@contextlib.contextmanager
def disk_full_is_one_line(folder: str | os.PathLike[str], then: str | Callable[[], str]) -> Iterator[None]:
    """Turn a full disk in the block into :func:`disk_full_error`'s line for ``folder``.

    The file it names is the one the failed write reports (its ``filename``, relative to
    ``folder`` where it lies inside), if any. A :class:`~armstrike.UserError` raised in the block
    (a more precise line of a writer inside it) passes as it is.

    Args:
        folder: the folder the block writes.
        then: what to do next (:func:`disk_full_error`), or a function that says it when the disk
            is full (what can be resumed depends on what was written by then).

    Example::

        with output_lock(out), disk_full_is_one_line(out, f"free some space, then run it again"):
            write_everything(out)
    """
    try:
        yield
    except UserError:
        raise
    except Exception as exc:
        full = _full_oserror(exc)
        if full is None:
            raise
        what = None
        if full.filename is not None:
            name = Path(os.fsdecode(full.filename))
            with contextlib.suppress(ValueError):
                name = name.relative_to(folder)
            what = name.as_posix()
        raise disk_full_error(folder, what, then() if callable(then) else then) from exc
