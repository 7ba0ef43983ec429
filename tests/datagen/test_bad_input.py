"""What a user can get wrong with ``python -m datagen``, each a row: one line, exit status 2,
no folder left behind; datasets whose files point out of their folder or are malformed,
which ``validate`` and ``preview`` name without opening anything outside or a traceback; and a
disk that fills during a render, one line, the render resumable."""

from __future__ import annotations

import errno
import json
import os
import shutil
from pathlib import Path

import pytest

from datagen.cli import main
from tests.datagen.conftest import assert_same_tree, tree_bytes

RENDER = ["--frames", "6", "--resolution", "64", "--shard-size", "3", "--workers", "1"]


@pytest.mark.parametrize(
    ("command", "argv", "message"),
    [
        ("render", ["--frames", "-3"], "--frames -3: must be at least 1"),
        ("render", ["--frames", "0"], "--frames 0: must be at least 1"),
        # beyond the bounds (they spun silently); each with a value refused after them, so that a row without the
        # bound renders nothing
        ("render", ["--frames", "1000000000000", "--seed", "-1"],
         "--frames 1000000000000: must be at most 10000000; MAX_FRAMES (datagen/cli.py)"),
        ("render-seq", ["--episodes", "1000000000", "--seed", "-1"],
         "--episodes 1000000000: must be at most 1000000; MAX_EPISODES (datagen/cli.py)"),
        ("bench", ["--frames", "10000001", "--workers", "0"], "--frames 10000001: must be at most 10000000; MAX_FRAMES"),
        ("render", ["--looks", "nope"], "unknown --looks 'nope'"),
        ("render", ["--resolution", "4000"], "--resolution 4000: must lie in [32, 1024]"),
        ("render", ["--resolution", "8"], "--resolution 8: must lie in [32, 1024]"),
        ("render", ["--workers", "0"], "--workers 0: must be at least 1"),
        ("render", ["--shard-size", "0"], "--shard-size 0: must be at least 1"),
        ("render", ["--seed", "-1"], "--seed -1: must be at least 0"),
        ("render", ["--level", "nope"], "unknown --level 'nope': use one of paper, aim"),
        ("render", ["--backend", "spark"], "unknown --backend 'spark': use one of local, ray"),
        ("render-seq", ["--episodes", "0"], "--episodes 0: must be at least 1"),
        ("render-seq", ["--episodes", "-2"], "--episodes -2: must be at least 1"),
        ("render-seq", ["--exposure-s", "0.5"], "--exposure-s 0.5: must lie in [0, 0.0166667]"),
        ("render-seq", ["--exposure-s", "nan"], "--exposure-s nan: must be a finite number"),
        ("render-seq", ["--exposure-s", "-0.001"], "--exposure-s -0.001: must lie in"),
        ("render-seq", ["--shard-size", "-1"], "--shard-size -1: must be at least 1"),
        ("render-seq", ["--level", "moon"], "unknown --level 'moon'"),
        ("render-seq", ["--looks", "fancy"], "unknown --looks 'fancy'"),
        ("bench", ["--frames", "0"], "--frames 0: must be at least 1"),
        ("bench", ["--workers", "-1"], "--workers -1: must be at least 1"),
        ("bench", ["--resolution", "0"], "--resolution 0: must lie in [32, 1024]"),
    ],
)
def test_a_bad_value_is_one_line_status_2_and_no_folder(command, argv, message, tmp_path: Path, capsys) -> None:
    out = tmp_path / "d"
    assert main([command, "--out", str(out), *argv]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and message in err[0], err
    assert not out.exists()


@pytest.mark.parametrize(
    ("command", "text", "message"),
    [
        ("render", '{"max_distractors": -1}', "looks.json: max_distractors -1: must lie in [0, 16]"),
        ("render", '{"ball_radii": []}', "looks.json: ball_radii []: give 1 to 16 radii, metres"),
        ("render", '{"strike_x": [0.85, 0.55]}', "looks.json: strike_x [0.85, 0.55]: give the low end first"),
        ("render", '{"p_shadow": 1.5}', "looks.json: p_shadow 1.5: must lie in [0, 1]"),
        ("render-seq", '{"p_texture": -0.5}', "looks.json: p_texture -0.5: must lie in [0, 1]"),
        ("render-seq", '{"ambient": [NaN, 0.5]}', "looks.json: ambient nan: must be a finite number"),
    ],
)
def test_a_config_file_out_of_range_is_one_line_status_2_and_no_folder(command, text, message, tmp_path: Path,
                                                                       capsys) -> None:
    out, config = tmp_path / "d", tmp_path / "looks.json"
    config.write_text(text)
    small = ["--frames", "2"] if command == "render" else ["--episodes", "1"]  # what a render would do is tiny
    assert main([command, "--out", str(out), "--config", str(config), *small, "--resolution", "32",
                 "--workers", "1"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and f"--config {config.parent}/{message}" in err[0], err
    assert not out.exists()


BENCH = ["bench", "--frames", "4", "--workers", "1", "--resolution", "32"]


@pytest.mark.parametrize("contents", ["a dataset", "other files"])
def test_bench_refuses_an_out_it_did_not_make_and_leaves_it_as_it_was(contents: str, small: Path, tmp_path: Path,
                                                                      capsys) -> None:
    if contents == "a dataset":
        out, what = _copy(small, tmp_path), "holds a dataset (dataset.json)"
    else:
        out, what = tmp_path / "mine", "is not empty (notes.txt)"
        out.mkdir()
        (out / "notes.txt").write_text("not the bench's")
    before = tree_bytes(out)
    assert main([*BENCH, "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and f"{out} {what}: the bench times a render from scratch" in err[0], err
    assert "choose a new or empty --out" in err[0]
    assert tree_bytes(out) == before


def test_bench_renders_into_an_empty_out_and_then_keeps_it(tmp_path: Path, capsys) -> None:
    out = tmp_path / "empty"
    out.mkdir()
    assert main([*BENCH, "--out", str(out)]) == 0
    assert (out / "dataset.json").is_file()
    figures = json.loads((out / "bench.json").read_text())
    assert figures["frames"] == 4 and figures["frames_per_s"] > 0 and figures["cpu_model"] and figures["commit"]
    before = tree_bytes(out)
    capsys.readouterr()
    assert main([*BENCH, "--out", str(out)]) == 2  # a second bench would time nothing: refused
    assert "holds a dataset" in capsys.readouterr().err and tree_bytes(out) == before


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["--count", "0"], "--count 0: must be at least 1"),
        (["--count", "-4"], "--count -4: must be at least 1"),
        (["--columns", "-1"], "--columns -1: must be at least 1"),
        (["--columns", "0"], "--columns 0: must be at least 1"),
    ],
)
def test_preview_counts_are_checked_before_reading(argv, message, tmp_path: Path, capsys) -> None:
    sheet = tmp_path / "sheets" / "sheet.png"
    assert main(["preview", str(tmp_path / "no-dataset"), "--out", str(sheet), *argv]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and message in err[0], err
    assert not sheet.parent.exists()


@pytest.fixture(scope="module")
def small(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Six 64 px frames in two shards (treat as read-only: copy it to break it)."""
    out = tmp_path_factory.mktemp("bad") / "data"
    assert main(["render", "--out", str(out), *RENDER, "--seed", "4"]) == 0
    return out


def _copy(small: Path, tmp_path: Path) -> Path:
    return Path(shutil.copytree(small, tmp_path / "data", symlinks=True))


def _rewrite_meta(root: Path, line: int, **fields) -> Path:
    meta = root / "shards" / "00000" / "meta.jsonl"
    lines = meta.read_text().splitlines()
    lines[line] = json.dumps(json.loads(lines[line]) | fields)
    meta.write_text("\n".join(lines) + "\n")
    return meta


def test_a_zero_byte_mask_in_preview_is_one_line(small: Path, tmp_path: Path, capsys) -> None:
    root = _copy(small, tmp_path)
    mask = root / "shards" / "00000" / "000001.mask.png"
    mask.write_bytes(b"")
    sheet = tmp_path / "sheet.png"
    assert main(["preview", str(root), "--out", str(sheet)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and str(mask) in err[0] and "not a readable PNG" in err[0], err
    assert not sheet.exists()


@pytest.mark.parametrize(("where", "message"), [
    ("{taken}/sheet.png", "--out {taken}/sheet.png: {taken} is a file, not a folder: choose another --out"),
    ("{folder}", "--out {folder} is a folder: give the path of a file to write"),
], ids=["a file in the way", "a folder"])
def test_preview_refuses_an_out_it_cannot_write_before_reading(where: str, message: str, small: Path, tmp_path: Path,
                                                               capsys) -> None:
    taken, folder = tmp_path / "taken", tmp_path / "sheet.png"
    taken.write_text("not a folder")
    folder.mkdir()
    names = {"taken": taken, "folder": folder}
    assert main(["preview", str(small), "--out", where.format(**names)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and message.format(**names) in err[0], err
    assert taken.read_text() == "not a folder" and not any(folder.iterdir())


def _validate(root: Path, capsys) -> list[str]:
    assert main(["validate", str(root)]) == 1
    return capsys.readouterr().out.strip().splitlines()


def test_validate_refuses_a_sha256sums_line_that_leads_out(small: Path, tmp_path: Path, capsys) -> None:
    root = _copy(small, tmp_path)
    secret = tmp_path / "outside" / "secret.txt"
    secret.parent.mkdir()
    secret.write_text("do not read me")
    sums = root / "shards" / "00000" / "SHA256SUMS"
    sums.write_text(sums.read_text() + f"{'0' * 64}  ../../../outside/secret.txt\n")
    out = _validate(root, capsys)
    n = len(sums.read_text().splitlines())
    assert any(f"{sums}:{n}:" in line and "leads outside" in line for line in out), out
    assert not any("valid" == line.rsplit(": ", 1)[-1] for line in out)


def test_validate_refuses_an_absolute_sha256sums_path_in_the_manifest(small: Path, tmp_path: Path, capsys) -> None:
    root = _copy(small, tmp_path)
    outside = tmp_path / "SHA256SUMS"
    shutil.copy(root / "shards" / "00000" / "SHA256SUMS", outside)
    doc = json.loads((root / "dataset.json").read_text())
    doc["shards"][0]["sha256sums"] = str(outside)
    (root / "dataset.json").write_text(json.dumps(doc))
    out = _validate(root, capsys)
    assert any("dataset.json: shards[0].sha256sums" in line and "leads outside" in line for line in out), out


def test_validate_refuses_a_frame_path_that_leads_out(small: Path, tmp_path: Path, capsys) -> None:
    root = _copy(small, tmp_path)
    evil = tmp_path / "outside" / "evil.png"
    evil.parent.mkdir()
    shutil.copy(root / "shards" / "00000" / "000000.rgb.png", evil)
    meta = _rewrite_meta(root, 0, rgb="../outside/evil.png")
    out = _validate(root, capsys)
    assert any(f"{meta}:1" in line and "leads outside" in line for line in out), out


def test_validate_refuses_a_symlink_out_of_the_dataset(small: Path, tmp_path: Path, capsys) -> None:
    root = _copy(small, tmp_path)
    evil = tmp_path / "evil.png"
    shutil.copy(root / "shards" / "00000" / "000000.rgb.png", evil)
    os.symlink(evil, root / "shards" / "00000" / "link.png")
    meta = _rewrite_meta(root, 0, rgb="shards/00000/link.png")
    out = _validate(root, capsys)
    assert any(f"{meta}:1" in line and "outside" in line for line in out), out


@pytest.mark.parametrize("junk", ["not a sums line", "abc  000000.rgb.png", f"{'g' * 64}  x.png"])
def test_validate_names_a_malformed_sha256sums_line(junk: str, small: Path, tmp_path: Path, capsys) -> None:
    root = _copy(small, tmp_path)
    sums = root / "shards" / "00001" / "SHA256SUMS"
    sums.write_text(junk + "\n" + sums.read_text())
    out = _validate(root, capsys)
    assert any(f"{sums}:1: not a '<sha256>  <file name>' line" in line for line in out), out


def test_validate_names_a_malformed_manifest_entry(small: Path, tmp_path: Path, capsys) -> None:
    root = _copy(small, tmp_path)
    doc = json.loads((root / "dataset.json").read_text())
    del doc["shards"][1]["meta"]
    doc["shards"][0]["frames"] = "many"
    (root / "dataset.json").write_text(json.dumps(doc))
    out = _validate(root, capsys)
    assert out[-1].endswith("problem(s)") and all("Traceback" not in line for line in out)
    assert any("shards[1].meta" in line for line in out), out


FULL_DISK = [
    # datagen render: a disk that fills while it writes the second shard's frame or its table (a traceback
    # before; a PNG that cv2.imwrite could not write was no error at all); the first shard is whole, and the
    # same command goes on from it
    ("000004.mask.png", "MB free) to write shards/00001.partial/000004.mask.png: the finished shards are whole; "
                        "free some space, then run the same command again: it goes on from them"),
    ("SHA256SUMS", "MB free) to write shards/00001.partial/SHA256SUMS: the finished shards are whole;"),
]


@pytest.mark.parametrize(("name", "fragment"), FULL_DISK, ids=["a frame", "a shard's table"])
def test_a_full_disk_is_one_line_and_the_render_resumes(name: str, fragment: str, small: Path, tmp_path: Path,
                                                        monkeypatch: pytest.MonkeyPatch, capsys) -> None:
    write_bytes = Path.write_bytes

    def filling(path: Path, data: bytes) -> int:
        if path.name == name and path.parent.name == "00001.partial":
            write_bytes(path, data[:10])  # its start, as a filling disk takes it
            raise OSError(errno.ENOSPC, "No space left on device")
        return write_bytes(path, data)

    monkeypatch.setattr(Path, "write_bytes", filling)
    out = tmp_path / "d"
    argv = ["render", "--out", str(out), *RENDER, "--seed", "4"]
    assert main(argv) == 2
    stderr = capsys.readouterr().err
    err = [line for line in stderr.splitlines() if line.startswith("error:")]  # the rest: the progress bar
    assert len(err) == 1 and "Traceback" not in stderr and stderr.strip().endswith(err[0]), stderr
    assert err[0].startswith(f"error: no space left on the device of {out} (") and fragment in err[0], err
    assert sorted(p.name for p in (out / "shards").iterdir()) == ["00000"]  # the failed shard's space given back
    monkeypatch.undo()
    assert main(argv) == 0
    assert_same_tree(out, small)  # what an uninterrupted render writes
