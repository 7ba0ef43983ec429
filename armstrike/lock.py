"""One writer per output folder: a lock file that names its holder, and workers that die with it.

:func:`output_lock` is what every writer of a folder (``datagen render``, ``render-seq``; later
``vision train``, ``rl train``) holds while it writes. The lock is ``FOLDER/.armstrike.lock``,
created atomically (``O_CREAT | O_EXCL``), holding the writer's pid, host, the start time of
its process and the command line, and ``flock``-ed for as long as the writer lives, so the
kernel says whether its holder is alive (a pid alone can be reused). A second writer is
refused with one :class:`~armstrike.UserError` line naming the pid and the folder; a lock
left by a writer that died (``kill -9``, a crash, a reboot) is taken over, with a log line.

:func:`die_with_parent` is for the worker processes a writer starts: when the writer dies,
they must not go on writing into its folder (nor into the folder of the next writer, who
took the lock over). Linux asks the kernel (``prctl(PR_SET_PDEATHSIG)``); elsewhere a
thread polls the parent's pid.
"""

from __future__ import annotations

import contextlib
import ctypes
import errno
import json
import logging
import os
import signal
import socket
import sys
import threading
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

from armstrike.cli import UserError

try:  # not on Windows: there the pid check stands alone
    import fcntl
except ImportError:  # pragma: no cover
    fcntl = None  # type: ignore[assignment]

__all__ = ["LOCK_NAME", "OutputLock", "die_with_parent", "output_lock"]

log = logging.getLogger(__name__)
LOCK_NAME = ".armstrike.lock"
"""The lock file's name inside the folder it guards (writers skip it as they skip their own files)."""
_PR_SET_PDEATHSIG = 1


def _process_start(pid: int) -> str | None:
    """The start time of process ``pid`` in clock ticks since boot (``/proc``), or None where
    there is no ``/proc``: with the pid it names one process, though pids are reused."""
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return None
    return stat.rpartition(")")[2].split()[19]


def _command_line() -> str:
    """This process's command, as typed: ``python -m datagen render --out D ...``."""
    argv0 = Path(sys.argv[0]) if sys.argv and sys.argv[0] else Path("python")
    prog = f"python -m {argv0.parent.name}" if argv0.name == "__main__.py" else argv0.name
    return " ".join([prog, *sys.argv[1:]])


def _pid_alive(pid: int, start: str | None) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        pass  # another user's process: it exists
    return start is None or _process_start(pid) in (None, start)


class OutputLock:
    """The lock on ``folder``: :meth:`acquire`, write, :meth:`release` (or use :func:`output_lock`).

    Args:
        folder: the folder to own; created (with its parents) by :meth:`acquire`.
        purpose: what the writer does, for the holder's line (``"datagen render"``).
    """

    def __init__(self, folder: str | os.PathLike[str], purpose: str = "") -> None:
        self.folder = Path(folder)
        self.path = self.folder / LOCK_NAME
        self.purpose = purpose or _command_line()
        self._fd: int | None = None
        self._created_folder = False

    @property
    def held(self) -> bool:
        """Whether this object holds the lock now."""
        return self._fd is not None

    def _record(self) -> bytes:
        return (json.dumps({"pid": os.getpid(), "host": socket.gethostname(), "process_start": _process_start(os.getpid()),
                            "started": time.strftime("%Y-%m-%dT%H:%M:%S%z"), "command": self.purpose}) + "\n").encode()

    def _holder(self) -> dict[str, Any]:
        """The lock file's record; an empty or broken one (a writer killed between creating and
        filling it) reads as ``{}``."""
        for _ in range(3):
            try:
                doc = json.loads(self.path.read_text())
                if isinstance(doc, dict):
                    return doc
            except FileNotFoundError:
                return {}
            except (OSError, ValueError):
                pass
            time.sleep(0.05)  # being written right now
        return {}

    def _flock(self, fd: int) -> bool:
        """Take the kernel's lock on ``fd`` without waiting; False if another process holds it."""
        if fcntl is None:
            return True
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            return False
        except OSError as exc:  # a file system without flock: the pid check decides alone
            if exc.errno not in (errno.ENOLCK, errno.EOPNOTSUPP, errno.EINVAL):
                raise
        return True

    def _refuse(self, holder: dict[str, Any]) -> UserError:
        who = f"pid {holder.get('pid', '?')}"
        if holder.get("host") and holder.get("host") != socket.gethostname():
            who += f" on {holder['host']}"
        since = f" since {holder['started']}" if holder.get("started") else ""
        return UserError(f"{self.folder} is being written by {who}{since} ({holder.get('command') or 'another writer'}): "
                         f"wait for it to finish or choose another output folder (if that process is gone, "
                         f"delete {self.path})")

    def acquire(self) -> OutputLock:
        """Create the folder if need be and take its lock; returns ``self``.

        Raises:
            UserError: another live writer holds it (one line naming its pid and the folder),
                or the folder cannot be created or written.
        """
        if self.held:
            return self
        try:
            self._created_folder = not self.folder.exists()
            self.folder.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise UserError(f"cannot write to {self.folder}: {exc.strerror}; choose a writable output folder") from exc
        for _ in range(20):
            try:
                fd = os.open(self.path, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o644)
            except FileExistsError:
                if self._take_over():
                    return self
                continue
            except OSError as exc:
                raise UserError(f"cannot write to {self.folder}: {exc.strerror}; choose a writable output folder") from exc
            if not self._flock(fd):  # someone took it over between our create and our flock: theirs
                os.close(fd)
                continue
            os.write(fd, self._record())
            os.fsync(fd)
            self._fd = fd
            return self
        raise UserError(f"{self.path}: could not take the lock (writers keep racing for it): try again")

    def _take_over(self) -> bool:
        """Take over an existing lock file if its writer is gone; raise if it lives. False: the
        file changed under us (released, or taken over by another): try again."""
        try:
            fd = os.open(self.path, os.O_RDWR)
        except FileNotFoundError:
            return False
        except OSError as exc:
            raise UserError(f"{self.path}: cannot open the lock ({exc.strerror}): is another user writing "
                            f"{self.folder}? Choose another output folder") from exc
        try:
            free = self._flock(fd)
            try:
                same = os.fstat(fd).st_ino == os.stat(self.path).st_ino
            except FileNotFoundError:
                same = False
            if not same:  # released (unlinked) while we opened it
                os.close(fd)
                return False
            holder = self._holder()
            pid, host = holder.get("pid"), holder.get("host")
            if not free or (isinstance(pid, int) and host == socket.gethostname()
                            and _pid_alive(pid, holder.get("process_start"))):
                raise self._refuse(holder)
            log.warning("%s: took over the lock of pid %s (%s), which is no longer running",
                        self.folder, pid if pid is not None else "?", holder.get("command") or "unknown command")
            os.ftruncate(fd, 0)
            os.pwrite(fd, self._record(), 0)
            os.fsync(fd)
        except BaseException:
            os.close(fd)
            raise
        self._fd = fd
        return True

    def release(self) -> None:
        """Remove the lock file and let go; a folder that :meth:`acquire` created and that is
        still empty is removed too (a writer that failed leaves no empty folder behind)."""
        if self._fd is None:
            return
        with contextlib.suppress(FileNotFoundError):
            self.path.unlink()
        os.close(self._fd)
        self._fd = None
        if self._created_folder:
            with contextlib.suppress(OSError):
                self.folder.rmdir()  # only if empty

    def __enter__(self) -> OutputLock:
        return self.acquire()

    def __exit__(self, *exc: object) -> None:
        self.release()


@contextlib.contextmanager
def output_lock(folder: str | os.PathLike[str], purpose: str = "") -> Iterator[Path]:
    """Hold the lock on ``folder`` (created if need be) for the block; yields the folder.

    Example::

        with output_lock(args.out):
            write_everything(args.out)

    Raises:
        UserError: another live writer holds the folder (:meth:`OutputLock.acquire`).
    """
    with OutputLock(folder, purpose) as lock:
        yield lock.folder


def _watch_parent(parent: int, sig: int) -> None:
    while True:
        time.sleep(0.5)
        if os.getppid() != parent:
            os.kill(os.getpid(), sig)
            return


def die_with_parent(sig: int = signal.SIGTERM, parent: int | None = None) -> None:
    """Have this process get ``sig`` (default SIGTERM) when its parent dies.

    Call it first thing in a worker process (a pool's ``initializer``). On Linux the kernel
    sends the signal (``prctl(PR_SET_PDEATHSIG)``, which fires when the thread that started
    the worker ends: start pools from a thread that lives as long as they do); elsewhere a
    daemon thread polls :func:`os.getppid` twice a second.

    Pass ``parent``, the starting process's pid (``initargs=(os.getpid(),)``): a parent killed
    while the worker was still importing has already left it to init, and only the pid it
    was started by tells that apart; the worker then gets ``sig`` at once.
    """
    if parent is None:
        parent = os.getppid()
    elif os.getppid() != parent:
        os.kill(os.getpid(), sig)
        return
    if sys.platform.startswith("linux"):
        try:
            libc = ctypes.CDLL(None, use_errno=True)
            if libc.prctl(_PR_SET_PDEATHSIG, int(sig), 0, 0, 0) == 0:
                if os.getppid() != parent:  # the parent died before prctl took effect
                    os.kill(os.getpid(), sig)
                return
        except (OSError, AttributeError):
            pass
    threading.Thread(target=_watch_parent, args=(parent, int(sig)), name="die-with-parent", daemon=True).start()
