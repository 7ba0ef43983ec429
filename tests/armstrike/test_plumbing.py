"""armstrike: atomic writes, the JSON reader's one-line errors, quiet progress bars in logs, a run
folder's check before a new run, an output folder probed before the work, a killed writer's
temporaries removed by the next, a full disk in one line."""

from __future__ import annotations

import errno
import io
import logging
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

from armstrike import (
    LOCK_NAME,
    UserError,
    atomic_files,
    atomic_path,
    atomic_write,
    check_new_run,
    clear_run,
    disk_full_is_one_line,
    output_lock,
    probe_out,
    progress,
    read_json,
    remove_temporaries,
    write_json,
)


def test_an_atomic_write_replaces_the_file_whole_and_a_failed_one_leaves_it(tmp_path: Path) -> None:
    path = tmp_path / "a.json"
    write_json(path, {"x": 1}, indent=1)
    assert read_json(path) == {"x": 1}
    with pytest.raises(RuntimeError), atomic_path(path) as tmp:
        assert tmp.suffix == ".json" and tmp.parent == tmp_path
        tmp.write_text("half")
        raise RuntimeError("killed mid-write")
    assert read_json(path) == {"x": 1}
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.json"]  # no temporary left behind
    atomic_write(tmp_path / "b.bin", b"\x00\x01")
    assert (tmp_path / "b.bin").read_bytes() == b"\x00\x01"


def test_a_unit_of_files_is_renamed_into_place_whole_or_its_last_file_is_absent(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    files = [tmp_path / "x.json", tmp_path / "x.zip"]  # the zip last: what a reader looks for

    def unit(text: str, fail: bool = False) -> None:
        with atomic_files(*files) as tmp:
            assert tmp.parent == tmp_path
            for f in files:
                (tmp / f.name).write_text(text)
            if fail:
                raise RuntimeError("killed mid-write")

    unit("1")
    assert [f.read_text() for f in files] == ["1", "1"]
    with pytest.raises(RuntimeError):
        unit("2", fail=True)
    assert [f.read_text() for f in files] == ["1", "1"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["x.json", "x.zip"]  # no temporary folder left
    replace = os.replace

    def killed_after_one(src: Path, dst: Path) -> None:
        replace(src, dst)
        raise KeyboardInterrupt

    monkeypatch.setattr(os, "replace", killed_after_one)
    with pytest.raises(KeyboardInterrupt):
        unit("3")
    assert files[0].read_text() == "3" and not files[1].exists()  # never the old zip beside the new JSON


def test_an_atomic_write_gets_the_mode_open_would_give_or_keeps_the_files(tmp_path: Path) -> None:
    mask = os.umask(0o022)
    try:
        atomic_write(tmp_path / "new.txt", "x")
        assert (tmp_path / "new.txt").stat().st_mode & 0o777 == 0o644  # not mkstemp's 0600
        os.chmod(tmp_path / "new.txt", 0o640)
        atomic_write(tmp_path / "new.txt", "y")
        assert (tmp_path / "new.txt").stat().st_mode & 0o777 == 0o640
    finally:
        os.umask(mask)


def test_read_json_names_the_file_and_the_fix(tmp_path: Path) -> None:
    with pytest.raises(UserError, match=r"missing: render one"):
        read_json(tmp_path / "none.json", missing_hint="render one")
    bad = tmp_path / "bad.json"
    bad.write_text("{")
    with pytest.raises(UserError, match=r"bad.json: not valid JSON .*: start again"):
        read_json(bad, invalid_hint="start again")


def test_a_bar_in_a_log_file_does_not_redraw_every_step(monkeypatch: pytest.MonkeyPatch) -> None:
    log = io.StringIO()
    monkeypatch.setattr(sys, "stderr", log)
    bar = progress(total=5000, desc="work", file=log)
    for i in range(5000):
        bar.update(1)
        bar.set_postfix(loss=f"{i:.4f}")
    bar.close()
    assert log.getvalue().count("\r") <= 3 and len(log.getvalue()) < 400


def test_a_new_run_needs_a_new_or_empty_folder_and_overwrite_clears_all_but_the_lock(tmp_path: Path) -> None:
    def is_run(folder: Path) -> bool:
        return (folder / "config.json").is_file()

    out = tmp_path / "run"
    assert check_new_run(out, "x train", is_run, overwrite=False) is False  # absent
    with output_lock(out):  # a folder holding only a lock is empty
        assert check_new_run(out, "x train", is_run, overwrite=False) is False
        (out / "config.json").write_text("{}")
        (out / "old" / "deep").mkdir(parents=True)
        with pytest.raises(UserError, match=r"holds a run of x train already \(config.json, old\): pass --resume"):
            check_new_run(out, "x train", is_run, overwrite=False)
        with pytest.raises(UserError, match="--data .* lies inside --out"):
            check_new_run(out, "x train", is_run, overwrite=True, inputs=[("--data", out / "old")])
        assert check_new_run(out, "x train", is_run, overwrite=True, inputs=[("--data", None), ("--init-from", "colour")])
        clear_run(out)
        assert [p.name for p in out.iterdir()] == [LOCK_NAME]
    (tmp_path / "file").write_text("")
    with pytest.raises(UserError, match="is a file, not a folder"):
        check_new_run(tmp_path / "file", "x train", is_run, overwrite=True)


def test_probe_out_makes_nothing_and_refuses_a_file_in_the_way_in_one_line(tmp_path: Path) -> None:
    assert probe_out(tmp_path / "a" / "b") == tmp_path / "a" / "b"
    assert probe_out(tmp_path / "c" / "sheet.png", file=True) == tmp_path / "c" / "sheet.png"
    assert not list(tmp_path.iterdir())  # no folder, and the probe's file is gone
    (tmp_path / "a").mkdir()
    taken = tmp_path / "taken"
    taken.write_text("mine")
    with pytest.raises(UserError, match=f"^--out {taken} is a file, not a folder: choose another --out$"):
        probe_out(taken)
    with pytest.raises(UserError, match=f"^--sheet {taken}/x/s.png: {taken} is a file, not a folder"):
        probe_out(taken / "x" / "s.png", "--sheet", file=True)
    with pytest.raises(UserError, match=f"^--out {tmp_path / 'a'} is a folder: give the path of a file"):
        probe_out(tmp_path / "a", file=True)
    assert taken.read_text() == "mine"


@pytest.mark.skipif(os.geteuid() == 0, reason="root writes into a read-only folder")
def test_probe_out_refuses_a_folder_it_cannot_write(tmp_path: Path) -> None:
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o555)
    try:
        with pytest.raises(UserError, match=f"^--out {ro}: cannot write to {ro} \\(Permission denied\\)"):
            probe_out(ro)
        with pytest.raises(UserError, match=f"^--out {ro}/sub: cannot write to {ro} "):
            probe_out(ro / "sub")
    finally:
        ro.chmod(0o755)


KILLED_MID_WRITE = """
import os, signal, sys
from pathlib import Path
from armstrike import atomic_files, atomic_path
out = Path(sys.argv[1])
with atomic_files(out / "ckpt" / "x.json", out / "ckpt" / "x.zip") as tmp:
    (tmp / "x.json").write_text("half")
    with atomic_path(out / "config.json") as part:
        part.write_text("half")
        os.kill(os.getpid(), signal.SIGKILL)
"""


def test_a_writer_killed_mid_write_leaves_temporaries_that_the_next_one_removes(tmp_path: Path,
                                                                                caplog: pytest.LogCaptureFixture) -> None:
    out = tmp_path / "run"
    (out / "ckpt").mkdir(parents=True)
    killed = subprocess.run([sys.executable, "-c", KILLED_MID_WRITE, str(out)], check=False,
                            cwd=Path(__file__).resolve().parents[2])
    assert killed.returncode == -9
    left = sorted(p.relative_to(out).as_posix() for p in out.rglob("*") if p.name != "ckpt")
    assert len(left) == 3 and left[0].startswith(".config.") and left[0].endswith(".tmp.json"), left
    assert left[1].startswith("ckpt/.x.") and left[1].endswith(".tmp") and left[2] == f"{left[1]}/x.json", left
    assert check_new_run(out / "ckpt", "x train", lambda f: False, overwrite=False) is False  # they count as nothing
    (out / ".notes.tmp").write_text("a user's")  # not of the writers' naming: kept
    (out / "ckpt" / "x.zip").write_text("a whole unit's")
    with caplog.at_level(logging.WARNING, logger="armstrike.io"):
        removed = remove_temporaries(out)
    assert sorted(p.relative_to(out).as_posix() for p in removed) == left[:2]
    assert sorted(p.relative_to(out).as_posix() for p in out.rglob("*")) == [".notes.tmp", "ckpt", "ckpt/x.zip"]
    lines = [r.getMessage() for r in caplog.records]
    assert len(lines) == 1 and f"{out}: removed 2 temporaries that a killed writer left" in lines[0], lines
    assert remove_temporaries(out) == [] and len(caplog.records) == 1  # nothing left: no line


def test_a_full_disk_is_one_line_naming_the_folder_its_free_space_and_the_file(tmp_path: Path) -> None:
    then = "free some space, then run it again"
    (tmp_path / "sub").mkdir()
    with pytest.raises(UserError) as info, disk_full_is_one_line(tmp_path, then), \
            atomic_path(tmp_path / "sub" / "config.json"):
        raise OSError(errno.ENOSPC, "No space left on device")  # the write of its temporary
    assert re.fullmatch(rf"no space left on the device of {tmp_path} \([0-9,]+ MB free\) to write sub/config.json: "
                        f"{then}", str(info.value)), info.value
    with pytest.raises(UserError, match=r"MB free\): it said so$"), disk_full_is_one_line(tmp_path, lambda: "it said so"):
        raise RuntimeError("safetensors: write failed") from OSError(errno.EDQUOT, "Disk quota exceeded")
    with pytest.raises(UserError, match="^a writer's own line$"), disk_full_is_one_line(tmp_path, then):
        raise UserError("a writer's own line") from OSError(errno.ENOSPC, "No space left on device")
    with pytest.raises(PermissionError), disk_full_is_one_line(tmp_path, then):
        raise PermissionError(errno.EACCES, "Permission denied")
    assert [p.name for p in tmp_path.rglob("*")] == ["sub"]  # the temporary went
