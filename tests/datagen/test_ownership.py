"""A render owns its folder: a kill of its main process alone (its workers die with it) resumes
byte-identical; a second render into the same folder is refused while the first goes on
intact; a resume re-checks every finished shard against its SHA256SUMS."""

from __future__ import annotations

import json
import logging
import os
import re
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

from armstrike import LOCK_NAME, UserError
from datagen.cli import main
from datagen.frames import render_dataset
from datagen.validate import validate_dataset
from tests.datagen.conftest import TINY, assert_same_tree

ARGS = ["--frames", "24", "--seed", "5", "--resolution", "64", "--shard-size", "2"]
SEQ_ARGS = ["--episodes", "4", "--seed", "3", "--resolution", "32", "--shard-size", "1"]


def _cmd(out: Path, workers: int, command: str = "render") -> list[str]:
    args = ARGS if command == "render" else SEQ_ARGS
    return [sys.executable, "-m", "datagen", command, "--out", str(out), *args, "--workers", str(workers)]


def _children(pid: int) -> list[int]:
    """The processes whose parent is ``pid`` (Linux ``/proc``)."""
    found = []
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                stat = (entry / "stat").read_text()
            except OSError:
                continue
            if int(stat.rpartition(")")[2].split()[1]) == pid:
                found.append(int(entry.name))
    return found


def _alive(pid: int) -> bool:
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return False
    return stat.rpartition(")")[2].split()[0] != "Z"


_WHOLE: dict[str, Path] = {}


def _whole(command: str, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The uninterrupted render of ``command`` the others must match byte for byte (made once)."""
    if command not in _WHOLE:
        out = tmp_path_factory.mktemp("own") / command
        subprocess.run(_cmd(out, 1, command), check=True, capture_output=True)
        _WHOLE[command] = out
    return _WHOLE[command]


@pytest.fixture(scope="module")
def whole(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return _whole("render", tmp_path_factory)


@pytest.mark.slow
@pytest.mark.parametrize("command", ["render", "render-seq"])
@pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="finds the workers through /proc")
def test_a_kill_of_the_main_process_alone_resumes_byte_identical(command: str, tmp_path: Path,
                                                                 tmp_path_factory: pytest.TempPathFactory) -> None:
    whole = _whole(command, tmp_path_factory)
    killed = tmp_path / "killed"
    proc = subprocess.Popen(_cmd(killed, 2, command), stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and proc.poll() is None and not (
            len(list((killed / "shards").glob("0000[0-9]"))) >= 2 and list((killed / "shards").glob("*.partial"))):
        time.sleep(0.01)
    assert proc.poll() is None, "the render ended before it could be killed mid-way"
    workers = _children(proc.pid)
    os.kill(proc.pid, signal.SIGKILL)  # the main process alone: its workers are not signalled
    proc.wait()
    assert workers, "the render had started no worker processes"
    deadline = time.monotonic() + 10
    while time.monotonic() < deadline and any(_alive(w) for w in workers):
        time.sleep(0.05)
    assert not any(_alive(w) for w in workers), "orphaned workers live on"
    assert json.loads((killed / "dataset.json").read_text())["status"] == "incomplete"
    assert (killed / LOCK_NAME).exists()  # the dead render's lock, to be taken over
    rerun = subprocess.run(_cmd(killed, 2, command), capture_output=True, text=True)
    assert rerun.returncode == 0, rerun.stderr[-2000:]
    assert "took over the lock" in rerun.stderr
    assert_same_tree(whole, killed)
    again = subprocess.run(_cmd(killed, 2, command), capture_output=True, text=True)  # finished: nothing to do
    assert again.returncode == 0 and re.search(r"\b0 (frames )?rendered now", again.stdout), again.stdout
    assert_same_tree(whole, killed)


@pytest.mark.slow
def test_a_second_writer_is_refused_and_the_first_finishes_intact(whole: Path, tmp_path: Path, capsys) -> None:
    out = tmp_path / "shared"
    first = subprocess.Popen(_cmd(out, 1), stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and not (out / "dataset.json").exists():
        time.sleep(0.01)
    os.kill(first.pid, signal.SIGSTOP)  # hold it mid-render, whatever the machine's speed
    try:
        status = main(["render", "--out", str(out), *ARGS, "--workers", "1"])
        err = capsys.readouterr().err.strip().splitlines()
    finally:
        os.kill(first.pid, signal.SIGCONT)
    assert status == 2
    assert len(err) == 1 and f"{out} is being written by pid {first.pid}" in err[0], err
    _, stderr = first.communicate(timeout=120)
    assert first.returncode == 0, stderr[-2000:]
    assert validate_dataset(out) == []
    assert_same_tree(whole, out)


def test_a_resume_renders_a_finished_shard_again_when_its_files_do_not_match(
        tiny_dataset: Path, tmp_path: Path, caplog: pytest.LogCaptureFixture) -> None:
    out = tmp_path / "d"
    render_dataset(TINY, out, workers=1)
    png = out / "shards" / "00001" / "000005.rgb.png"
    data = bytearray(png.read_bytes())
    data[-20] ^= 0xFF  # one changed byte, under the final name
    png.write_bytes(bytes(data))
    (out / "shards" / "00002" / "000009.mask.png").unlink()  # and one missing file
    doc = json.loads((out / "dataset.json").read_text())
    doc.update(status="incomplete", shards=[])
    (out / "dataset.json").write_text(json.dumps(doc))
    with caplog.at_level(logging.WARNING, logger="datagen.render"):
        result = render_dataset(TINY, out, workers=1)
    assert result.rendered_frames == 4 + 2  # shards 1 and 2 again; 0 was trusted
    assert "rendering shard 1 again" in caplog.text and "rendering shard 2 again" in caplog.text
    assert_same_tree(tiny_dataset, out)


def test_a_resume_refuses_a_shard_that_links_out_of_the_dataset(tmp_path: Path) -> None:
    out, elsewhere = tmp_path / "d", tmp_path / "elsewhere"
    render_dataset(TINY, out, workers=1)
    shard = out / "shards" / "00001"
    shard.rename(elsewhere)
    shard.symlink_to(elsewhere, target_is_directory=True)
    doc = json.loads((out / "dataset.json").read_text())
    doc.update(status="incomplete", shards=[])
    (out / "dataset.json").write_text(json.dumps(doc))
    with pytest.raises(UserError, match="00001 is a symbolic link"):
        render_dataset(TINY, out, workers=1)
    assert sorted(p.name for p in elsewhere.iterdir())  # what it points to is left alone


def test_a_stale_lock_is_taken_over_and_a_finished_render_leaves_no_lock(tmp_path: Path, caplog) -> None:
    out = tmp_path / "d"
    out.mkdir()
    dead = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True, text=True)
    (out / LOCK_NAME).write_text(json.dumps({"pid": int(dead.stdout), "host": socket.gethostname()}))
    with caplog.at_level(logging.WARNING, logger="armstrike.lock"):
        render_dataset(TINY, out, workers=1)
    assert "took over the lock" in caplog.text
    assert not (out / LOCK_NAME).exists()
    assert validate_dataset(out) == []
