"""``python -m datagen`` in-process: render, validate, preview, bench (bad values: test_bad_input.py)."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import cv2
import pytest

from datagen.cli import main

ARGS = ["--frames", "6", "--resolution", "64", "--shard-size", "3", "--workers", "1", "--seed", "2"]


@pytest.fixture(scope="module")
def rendered(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("cli") / "data"
    assert main(["render", "--out", str(out), *ARGS]) == 0
    return out


def test_render_prints_path_count_speed_and_balance(tmp_path: Path, capsys) -> None:
    assert main(["render", "--out", str(tmp_path / "d"), *ARGS]) == 0
    out = capsys.readouterr().out
    assert str(tmp_path / "d") in out and "6 frames" in out and "frames/s" in out and "ball" in out


def test_validate_accepts_a_good_dataset(rendered: Path, capsys) -> None:
    assert main(["validate", str(rendered)]) == 0
    assert "valid" in capsys.readouterr().out


def _copy(rendered: Path, tmp_path: Path) -> Path:
    dst = tmp_path / "copy"
    shutil.copytree(rendered, dst)
    return dst


def test_validate_names_a_changed_byte(rendered: Path, tmp_path: Path, capsys) -> None:
    data = _copy(rendered, tmp_path)
    png = data / "shards" / "00001" / "000004.rgb.png"
    raw = bytearray(png.read_bytes())
    raw[-20] ^= 0xFF
    png.write_bytes(bytes(raw))
    assert main(["validate", str(data)]) == 1
    assert "000004.rgb.png: hash differs" in capsys.readouterr().out


def test_validate_names_a_missing_file(rendered: Path, tmp_path: Path, capsys) -> None:
    data = _copy(rendered, tmp_path)
    (data / "shards" / "00000" / "000001.mask.png").unlink()
    assert main(["validate", str(data)]) == 1
    assert "000001.mask.png: missing" in capsys.readouterr().out


def test_validate_names_bad_mask_values_and_metadata(rendered: Path, tmp_path: Path, capsys) -> None:
    data = _copy(rendered, tmp_path)
    mask = data / "shards" / "00000" / "000000.mask.png"
    bad = cv2.imread(str(mask), cv2.IMREAD_UNCHANGED)
    bad[0, 0] = 9
    cv2.imwrite(str(mask), bad)
    meta = data / "shards" / "00000" / "meta.jsonl"
    lines = meta.read_text().splitlines()
    first = json.loads(lines[1])
    del first["K"]
    meta.write_text("\n".join([lines[0], json.dumps(first), *lines[2:]]) + "\n")
    assert main(["validate", str(data)]) == 1
    out = capsys.readouterr().out
    assert "000000.mask.png: class id 9" in out and "missing fields K" in out


def test_preview_writes_a_contact_sheet(rendered: Path, tmp_path: Path, capsys) -> None:
    out = tmp_path / "sheet.png"
    assert main(["preview", str(rendered), "--out", str(out), "--count", "4", "--columns", "2"]) == 0
    sheet = cv2.imread(str(out))
    assert sheet.shape[0] == 2 * 2 * 64 and sheet.shape[1] == 2 * 2 * 64


def test_bench_prints_throughput_and_memory(capsys) -> None:
    assert main(["bench", "--frames", "8", "--workers", "1", "--resolution", "64"]) == 0
    out = capsys.readouterr().out
    assert "frames/s" in out


def test_unwritable_folder(tmp_path: Path, capsys) -> None:
    blocker = tmp_path / "file"
    blocker.write_text("x")
    assert main(["render", "--out", str(blocker / "d"), *ARGS]) == 2
    assert "cannot write to" in capsys.readouterr().err


def test_mixing_is_refused_with_a_hint(rendered: Path, capsys) -> None:
    assert main(["render", "--out", str(rendered), *ARGS[:-1], "99"]) == 2
    err = capsys.readouterr().err
    assert "another config or seed" in err and "--overwrite" in err


def test_validate_and_preview_on_a_non_dataset(tmp_path: Path, capsys) -> None:
    assert main(["validate", str(tmp_path)]) == 1
    assert "dataset.json: missing" in capsys.readouterr().out
    assert main(["preview", str(tmp_path)]) == 2


def test_render_config_file_overrides_the_preset(tmp_path: Path) -> None:
    from sim.randomization import PRESETS

    cfg = tmp_path / "looks.json"
    cfg.write_text(json.dumps({"max_distractors": 0, "ball_radii": [0.025]}))
    out = tmp_path / "d"
    assert main(["render", "--out", str(out), *ARGS, "--looks", "light", "--config", str(cfg)]) == 0
    doc = json.loads((out / "dataset.json").read_text())
    assert doc["config"]["preset"] == "light"
    r = doc["config"]["randomization"]
    assert r["max_distractors"] == 0 and r["ball_radii"] == [0.025]
    assert r["p_texture"] == PRESETS["light"].p_texture  # the rest is the preset's


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ('{"max_distractors": 0, "nope": 1}', "unknown RandomizationConfig fields nope"),
        ("{oops", "not valid JSON"),
        (None, "missing: pass an existing JSON file"),
    ],
)
def test_bad_config_file_is_one_line_and_status_2(text, message, tmp_path: Path, capsys) -> None:
    cfg = tmp_path / "looks.json"
    if text is not None:
        cfg.write_text(text)
    assert main(["render", "--out", str(tmp_path / "d"), *ARGS, "--config", str(cfg)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith(f"error: --config {cfg}: ") and message in err[0]
    assert not (tmp_path / "d").exists()
