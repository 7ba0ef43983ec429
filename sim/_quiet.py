"""Silence what pybullet prints past Python, straight to the C-level stdout and stderr.

pybullet writes ``pybullet build time: ...`` to file descriptor 2 when it is first
imported, and a client writes ``argv[0]=`` to file descriptor 1 when it connects;
neither goes through ``sys.stdout``/``sys.stderr``. :func:`quiet_c_output` points
those descriptors at ``/dev/null`` around such calls, so that every CLI prints only
its own lines.
"""

from __future__ import annotations

import contextlib
import ctypes
import os
import sys
from collections.abc import Iterator

__all__ = ["quiet_c_output"]


def _flush_c_stdio() -> None:
    """Flush the C library's stdio buffers (a ``printf`` may still sit in one)."""
    try:
        ctypes.CDLL(None).fflush(None)
    except (OSError, AttributeError, TypeError):  # no C library to ask: nothing to flush
        pass


@contextlib.contextmanager
def quiet_c_output(fds: tuple[int, ...] = (1, 2)) -> Iterator[None]:
    """Send file descriptors ``fds`` (stdout and stderr) to ``/dev/null`` inside the block.

    Python's ``sys.stdout`` and ``sys.stderr`` are flushed first, so nothing printed
    before the block is lost; C stdio is flushed before the descriptors are restored,
    so nothing printed inside leaks out later. A descriptor that is closed (or cannot
    be duplicated) is left alone: there is no output on it to protect. An exception
    raised inside the block propagates after the descriptors are restored, so its
    traceback is seen.
    """
    for stream in (sys.stdout, sys.stderr):
        with contextlib.suppress(Exception):
            stream.flush()
    saved: dict[int, int] = {}
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
    except OSError:
        yield
        return
    try:
        for fd in fds:
            try:
                saved[fd] = os.dup(fd)
            except OSError:
                continue
            os.dup2(devnull, fd)
        yield
    finally:
        _flush_c_stdio()
        for fd, copy in saved.items():
            os.dup2(copy, fd)
            os.close(copy)
        os.close(devnull)
