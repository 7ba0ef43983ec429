"""armstrike.lock: one writer per folder, a dead writer's lock taken over, workers that die
with their parent."""

from __future__ import annotations

import json
import logging
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

from armstrike import LOCK_NAME, OutputLock, UserError, output_lock


def test_a_second_writer_is_refused_with_one_line_naming_the_pid_and_folder(tmp_path: Path) -> None:
    out = tmp_path / "out"
    with output_lock(out):
        holder = json.loads((out / LOCK_NAME).read_text())
        assert holder["pid"] == os.getpid() and holder["host"] == socket.gethostname()
        with pytest.raises(UserError) as info:
            OutputLock(out).acquire()
        message = str(info.value)
        assert "\n" not in message and f"{out} is being written by pid {os.getpid()}" in message
    assert not (out / LOCK_NAME).exists()
    assert not out.exists()  # it made the folder and wrote nothing: it leaves none behind
    with output_lock(out):  # free again
        (out / "kept").write_text("x")
    assert sorted(p.name for p in out.iterdir()) == ["kept"]


@pytest.mark.parametrize("content", ["", "{broken", "dead pid"])
def test_a_lock_whose_writer_is_gone_is_taken_over(content: str, tmp_path: Path,
                                                   caplog: pytest.LogCaptureFixture) -> None:
    out = tmp_path / "out"
    out.mkdir()
    if content == "dead pid":
        dead = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True, text=True)
        content = json.dumps({"pid": int(dead.stdout), "host": socket.gethostname(), "command": "render"})
    (out / LOCK_NAME).write_text(content)
    with caplog.at_level(logging.WARNING, logger="armstrike.lock"), output_lock(out):
        assert json.loads((out / LOCK_NAME).read_text())["pid"] == os.getpid()
    assert "took over the lock" in caplog.text
    assert out.exists() and not (out / LOCK_NAME).exists()


def test_a_live_writers_lock_is_refused_even_when_another_process_holds_it(tmp_path: Path) -> None:
    out = tmp_path / "out"
    code = ("import sys, time; from armstrike import output_lock\n"
            "with output_lock(sys.argv[1]):\n    print('held', flush=True); time.sleep(60)\n")
    proc = subprocess.Popen([sys.executable, "-c", code, str(out)], stdout=subprocess.PIPE, text=True)
    try:
        assert proc.stdout.readline().strip() == "held"
        with pytest.raises(UserError, match=f"being written by pid {proc.pid}"):
            OutputLock(out).acquire()
    finally:
        proc.kill()
        proc.wait()
    with output_lock(out):  # killed: its lock is stale now
        pass


_GRANDCHILD = """
import sys, time
if sys.argv[1] == "poll":
    sys.platform = "other"  # the watchdog thread, as off Linux
from armstrike import die_with_parent
die_with_parent()
print("ready", flush=True)
time.sleep(60)
"""
_CHILD = """
import subprocess, sys, time
p = subprocess.Popen([sys.executable, "-c", sys.argv[1], sys.argv[2]], stdout=subprocess.PIPE, text=True)
assert p.stdout.readline().strip() == "ready"
print(p.pid, flush=True)
time.sleep(60)
"""


@pytest.mark.parametrize("how", ["prctl", "poll"])
@pytest.mark.skipif(sys.platform != "linux" or not Path("/proc/self/stat").exists(), reason="Linux /proc")
def test_a_worker_dies_with_its_parent(how: str) -> None:
    child = subprocess.Popen([sys.executable, "-c", _CHILD, _GRANDCHILD, how], stdout=subprocess.PIPE, text=True)
    grandchild = int(child.stdout.readline())
    os.kill(child.pid, signal.SIGKILL)  # the parent alone
    child.wait()
    deadline = time.monotonic() + 5
    gone = False
    while time.monotonic() < deadline and not gone:
        try:
            gone = Path(f"/proc/{grandchild}/stat").read_text().rpartition(")")[2].split()[0] == "Z"
        except OSError:
            gone = True
        time.sleep(0.05)
    if not gone:
        os.kill(grandchild, signal.SIGKILL)
    assert gone, f"the worker ({how}) outlived its parent"


def test_a_worker_whose_parent_died_before_it_started_ends_at_once() -> None:
    """A parent killed while its worker still imported has left it to init: told the pid it was
    started by, the worker sees it is not its parent now and ends."""
    code = "import sys; from armstrike import die_with_parent; die_with_parent(parent=int(sys.argv[1])); print('lived')"
    not_the_parent = os.getppid()  # pytest's parent, never the subprocess's
    done = subprocess.run([sys.executable, "-c", code, str(not_the_parent)], capture_output=True, text=True,
                          timeout=60)
    assert done.returncode == -signal.SIGTERM and "lived" not in done.stdout, (done.returncode, done.stderr)
    kept = subprocess.run([sys.executable, "-c", code, str(os.getpid())], capture_output=True, text=True, timeout=60)
    assert kept.returncode == 0 and "lived" in kept.stdout, kept.stderr
