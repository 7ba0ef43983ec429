"""What a user can get wrong with ``python -m vision``, each a row: one line, exit status 2,
no output folder left behind; files a checkpoint or a dataset holds that are out of range or
point out of their folder; frames the Detector cannot describe; a disk that fills during a
run, one line, the run resumable."""

from __future__ import annotations

import errno
import json
import math
import shutil
from pathlib import Path

import numpy as np
import pytest

from armstrike import UserError
from vision import epoch as epoch_module
from vision.checkpoint import CHECKPOINT_FORMAT, CHECKPOINT_VERSION, read_detector_config
from vision.cli import main
from vision.data import read_dataset
from vision.sequences import read_sequences
from vision.tracking.noise import TRACKER_NOISE_FORMAT, read_tracker_noise

TRAIN = ["train", "--data", "D", "--out", "{out}"]
BENCH = ["benchmark", "--detector", "C", "--data", "D", "--out", "{out}"]
TRACK = ["track-benchmark", "--detector", "truth", "--data", "D", "--out", "{out}"]
FIT = ["fit-tracker", "--detector", "{out}", "--data", "D"]
PARETO = ["pareto", "--detectors", "C", "--data", "D", "--out", "{out}"]


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (TRAIN + ["--lr", "nan"], "--lr nan: must be a finite number"),
        (PARETO + ["--window-px", "48"], "--window-px 48 must be a multiple of 32"),
        (PARETO + ["--batch", "0"], "--batch 0: must be at least 1"),
        (PARETO + ["--budget-s", "nan"], "--budget-s nan: must be a finite number"),
        (PARETO + ["--budget-s", "0"], "--budget-s 0.0: must lie in (0, 60]"),
        (PARETO + ["--max-frames", "0"], "--max-frames 0: must be at least 1"),
        (TRAIN + ["--lr", "0"], "--lr 0.0: must be greater than 0"),
        (TRAIN + ["--lr", "inf"], "--lr inf: must be a finite number"),
        (TRAIN + ["--threads", "-1"], "--threads -1: must be at least 1"),
        (TRAIN + ["--threads", "0"], "--threads 0: must be at least 1"),
        (TRAIN + ["--epochs", "0"], "--epochs 0: must be at least 1"),
        (TRAIN + ["--batch-size", "-2"], "--batch-size -2: must be at least 1"),
        (TRAIN + ["--val-fraction", "1.5"], "--val-fraction 1.5: must lie in (0, 1)"),
        (TRAIN + ["--val-fraction", "nan"], "--val-fraction nan: must be a finite number"),
        (TRAIN + ["--weight-decay", "-1"], "--weight-decay -1.0: must be at least 0"),
        (TRAIN + ["--augment", "2"], "--augment 2.0: must lie in [0, 1]"),
        (TRAIN + ["--dice-weight", "nan"], "--dice-weight nan: must be a finite number"),
        (TRAIN + ["--dice-weight", "0", "--focal-weight", "0"], "both 0"),
        (TRAIN + ["--image-size", "48"], "--image-size 48 must be a multiple of 32"),
        (TRAIN + ["--encoder-depth", "7"], "--encoder-depth 7: use 3, 4 or 5"),
        (TRAIN + ["--crop", "0"], "--crop 0 must be a multiple of 32"),
        (TRAIN + ["--max-frames", "0"], "--max-frames 0: must be at least 1"),
        (TRAIN + ["--seq-stride", "0"], "--seq-stride 0: must be at least 1"),
        (TRAIN + ["--stop-after", "0"], "--stop-after 0: must be at least 1"),
        (TRAIN + ["--seed", "-1"], "--seed -1: must be at least 0"),
        (TRAIN + ["--device", "gpu"], "--device 'gpu': use auto, cpu, cuda or cuda:N"),
        (TRAIN + ["--resume", "R", "--overwrite"], "pass --resume RUN (continue the run there) or --overwrite"),
        (BENCH + ["--threads", "-1"], "--threads -1: must be at least 1"),
        (BENCH + ["--batch-size", "0"], "--batch-size 0: must be at least 1"),
        (BENCH + ["--latency-repeats", "0"], "--latency-repeats 0: must be at least 1"),
        (BENCH + ["--max-frames", "-5"], "--max-frames -5: must be at least 1"),
        (BENCH + ["--gallery", "-1"], "--gallery -1: must be at least 0"),
        (BENCH + ["--visible-fraction", "nan"], "--visible-fraction nan: must be a finite number"),
        (TRACK + ["--threads", "-1"], "--threads -1: must be at least 1"),
        (TRACK + ["--max-episodes", "0"], "--max-episodes 0: must be at least 1"),
        (TRACK + ["--batch-size", "0"], "--batch-size 0: must be at least 1"),
        (TRACK + ["--window-px", "-3"], "--window-px -3: must be at least 0"),
        (TRACK + ["--gallery", "-2"], "--gallery -2: must be at least 0"),
        (TRACK + ["--window-detector", "W"], "--window-detector segments the fast path's windows"),
    ],
    ids=lambda v: " ".join(v) if isinstance(v, list) else None,
)
def test_a_bad_value_is_one_line_status_2_and_no_folder(argv, message, tmp_path: Path, capsys) -> None:
    out = tmp_path / "out"
    assert main([a.format(out=out) for a in argv]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and message in err[0], err
    assert not out.exists()


@pytest.mark.parametrize(("argv", "message"), [
    (["--max-episodes", "-1"], "--max-episodes -1: must be at least 1"),
    (["--max-episodes", "0"], "--max-episodes 0: must be at least 1"),
    (["--stride", "0"], "--stride 0: must be at least 1"),
    (["--threads", "-1"], "--threads -1: must be at least 1"),
])
def test_fit_tracker_refuses_a_bad_value_and_keeps_tracker_json(argv, message, tmp_path: Path, capsys) -> None:
    ckpt = tmp_path / "ckpt"
    ckpt.mkdir()
    before = json.dumps({"format": TRACKER_NOISE_FORMAT, "fields": {"sigma_uv_px": 0.5}})
    (ckpt / "tracker.json").write_text(before)
    assert main([a.format(out=ckpt) for a in FIT] + argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and message in err[0], err
    assert (ckpt / "tracker.json").read_text() == before


@pytest.mark.parametrize(("fields", "message"), [
    ({"sigma_uv_px": -5}, "sigma_uv_px -5: must lie in (0, 100]"),
    ({"radius_px_scale": math.nan}, "radius_px_scale nan: must be a finite number"),
    ({"radius_px_scale": 40.0}, "radius_px_scale 40.0: must lie in [0.5, 2]"),
    ({"sigma_r_px": 0}, "sigma_r_px 0: must lie in (0, 100]"),
    ({"radius_flight_sigma_m": "small"}, "radius_flight_sigma_m 'small': must be a number"),
    ({"sigma_uv_px": 1e308}, "sigma_uv_px 1e+308: must lie in (0, 100]"),
    ({"sigma_uv_partial_px": 250.0}, "sigma_uv_partial_px 250.0: must lie in (0, 100]"),
    ({"radius_flight_sigma_m": 1.0}, "radius_flight_sigma_m 1.0: must lie in (0, 0.05]"),
])
def test_a_tracker_json_out_of_range_is_refused_on_load(fields, message, tmp_path: Path) -> None:
    (tmp_path / "tracker.json").write_text(json.dumps({"format": TRACKER_NOISE_FORMAT, "fields": fields}))
    with pytest.raises(UserError, match="fit-tracker") as info:
        read_tracker_noise(tmp_path)
    assert message in str(info.value) and "tracker.json" in str(info.value)


@pytest.mark.parametrize(("change", "message"), [
    ({"ball_radius_m": -0.02}, "ball_radius_m -0.02: must be greater than 0"),
    ({"bucket_rim_z_world": math.nan}, "bucket_rim_z_world nan: must be a finite number"),
    ({"bucket_height_m": 0}, "bucket_height_m 0: must be greater than 0"),
    ({"input_size": [50, 64]}, "multiples of 32"),
    ({"camera": {"K": [[1, 0], [0, 1]], "T_cam_world": np.eye(4).tolist(), "width": 64, "height": 64}},
     "camera.K: not a 3x3 matrix"),
    ({"normalisation": {"mean": [0, 0, 0], "std": [1, 0, 1]}}, "normalisation.std 0: must be greater than 0"),
    ({"encoder_depth": 9}, "encoder_depth 9"),
    ({"classes": "background,table,arm,ball,bucket"},
     "classes 'background,table,arm,ball,bucket': must be a list of {\"id\": N, \"name\": NAME} objects"),
    ({"classes": [{"id": 0, "name": 7}]}, "classes [{'id': 0, 'name': 7}]: must be a list of"),
    ({"weights_sha256": "abc"}, "weights_sha256 'abc': not a SHA-256 (64 lowercase hex digits)"),
    ({"weights_sha256": "A" * 64}, "weights_sha256 'AAAA"),
    ({"weights_sha256": 7}, "weights_sha256 7: not a SHA-256"),
])
def test_a_detector_json_out_of_range_is_refused_on_load(change, message, tmp_path: Path) -> None:
    doc = {"format": CHECKPOINT_FORMAT, "format_version": CHECKPOINT_VERSION} | change
    (tmp_path / "detector.json").write_text(json.dumps(doc))
    with pytest.raises(UserError) as info:
        read_detector_config(tmp_path)
    assert message in str(info.value) and "detector.json" in str(info.value)


@pytest.mark.slow
def test_a_frame_of_another_size_without_its_camera_is_refused_by_the_detector(tiny_run: Path) -> None:
    from vision.detector import Detector

    det = Detector.load(tiny_run, device="cpu")
    with pytest.raises(ValueError, match="frames of 50x50 px: this detector's camera sees 64x64 px frames"):
        det.detect(np.zeros((50, 50, 3), np.uint8))  # the nominal camera's K does not describe them
    with pytest.raises(ValueError, match="64x64"):
        det.detect_batch(np.zeros((2, 64, 96, 3), np.uint8))
    K = det.K * [[0.5], [0.5], [1]]  # a frame of half the size, with its own camera: it is described
    assert det.detect(np.zeros((32, 32, 3), np.uint8), K).ball_found in (False, True)


def _broken_copy(src: Path, tmp_path: Path) -> Path:
    return Path(shutil.copytree(src, tmp_path / "data", symlinks=True))


def _rewrite_first_line(path: Path, **fields) -> None:
    lines = path.read_text().splitlines()
    lines[0] = json.dumps(json.loads(lines[0]) | fields)
    path.write_text("\n".join(lines) + "\n")


def test_a_frame_path_out_of_the_dataset_is_refused_naming_file_and_line(tiny_dataset: Path, tmp_path: Path) -> None:
    root = _broken_copy(tiny_dataset, tmp_path)
    meta = root / "shards" / "00000" / "meta.jsonl"
    _rewrite_first_line(meta, rgb="../outside/evil.png")
    with pytest.raises(UserError, match="leads outside") as info:
        read_dataset(root)
    assert f"{meta}:1" in str(info.value)


def test_an_absolute_sha256sums_path_is_refused(tiny_dataset: Path, tmp_path: Path) -> None:
    root = _broken_copy(tiny_dataset, tmp_path)
    doc = json.loads((root / "dataset.json").read_text())
    doc["shards"][0]["sha256sums"] = str((root / "shards" / "00000" / "SHA256SUMS").resolve())
    (root / "dataset.json").write_text(json.dumps(doc))
    with pytest.raises(UserError, match=r"dataset.json: shards\[0\].sha256sums: .* leads outside"):
        read_dataset(root, verify_hashes=True)


def test_a_symlink_out_of_a_sequence_dataset_is_refused(tiny_sequences: Path, tmp_path: Path) -> None:
    root = _broken_copy(tiny_sequences, tmp_path)
    meta = root / "shards" / "00000" / "meta.jsonl"
    first = json.loads(meta.read_text().splitlines()[0])
    evil = tmp_path / "evil.png"
    shutil.copy(root / first["rgb"], evil)
    (root / "shards" / "00000" / "link.png").symlink_to(evil)
    _rewrite_first_line(meta, rgb="shards/00000/link.png")
    with pytest.raises(UserError, match="outside") as info:
        read_sequences(root)
    assert f"{meta}:1" in str(info.value)


def test_track_benchmark_on_a_dataset_that_points_out_is_one_line(tiny_sequences: Path, tmp_path: Path,
                                                                  capsys) -> None:
    root = _broken_copy(tiny_sequences, tmp_path)
    _rewrite_first_line(root / "shards" / "00000" / "meta.jsonl", mask="../../outside.png")
    out = tmp_path / "report"
    assert main(["track-benchmark", "--detector", "truth", "--data", str(root), "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "leads outside" in err[0] and "meta.jsonl:1" in err[0], err
    assert not out.exists()


def test_a_second_train_into_a_run_folder_being_written_is_refused(tiny_dataset: Path, tmp_path: Path,
                                                                   capsys) -> None:
    from armstrike import output_lock

    out = tmp_path / "run"
    with output_lock(out):  # another process's run, as far as the lock can tell
        assert main(["train", "--data", str(tiny_dataset), "--out", str(out), "--epochs", "1"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and f"{out} is being written by pid" in err[0], err
    assert not out.exists()


TINY_TRAIN = ["--epochs", "1", "--batch-size", "4", "--max-frames", "8", "--val-fraction", "0.25",
              "--no-tensorboard", "--no-keep-epochs"]


def _tree(root: Path) -> dict[str, bytes]:
    return {p.relative_to(root).as_posix(): p.read_bytes() for p in sorted(root.rglob("*")) if p.is_file()}


@pytest.mark.parametrize(("case", "extra", "fragment"), [
    ("finished", [], "{out} holds a run of vision train already (best, config.json, history.jsonl, last): "
                     "pass --resume {out} to go on with it, or --overwrite to delete it and start this one"),
    ("killed", [], "{out} holds a run of vision train already (config.json): pass --resume {out}"),
    ("other", [], "{out} is not empty (notes.txt) and holds no run of vision train: choose a new or empty --out"),
    ("other", ["--overwrite"], "{out} is not empty (notes.txt) and holds no run of vision train"),
    ("finished", ["--overwrite", "--init-from", "{out}/best"],
     "--init-from {out}/best lies inside --out {out}, which --overwrite would delete first"),
], ids=["a finished run", "a run killed in its first epoch", "other files", "other files --overwrite",
        "--overwrite its own --init-from"])
def test_train_refuses_an_out_it_did_not_make_and_leaves_it_as_it_was(case: str, extra: list[str], fragment: str,
                                                                      tiny_run: Path, tiny_dataset: Path,
                                                                      tmp_path: Path, capsys) -> None:
    out = tmp_path / "run"
    if case == "finished":
        shutil.copytree(tiny_run, out)
    else:
        out.mkdir()
        if case == "killed":  # what train writes before its first epoch
            shutil.copy(tiny_run / "config.json", out / "config.json")
        else:
            (out / "notes.txt").write_text("not a run")
    before = _tree(out)
    argv = ["train", "--data", str(tiny_dataset), "--out", str(out), *TINY_TRAIN, *extra]
    assert main([a.format(out=out) for a in argv]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and fragment.format(out=out) in err[0], err
    assert _tree(out) == before


@pytest.mark.parametrize("command", ["benchmark", "track-benchmark"])
def test_an_out_that_is_a_file_is_refused_before_the_work(command: str, tiny_run: Path, tiny_dataset: Path,
                                                          tiny_sequences: Path, tmp_path: Path, capsys) -> None:
    taken = tmp_path / "taken"
    taken.write_text("not a folder")
    argv = {"benchmark": ["benchmark", "--detector", str(tiny_run), "--data", str(tiny_dataset), "--no-latency"],
            "track-benchmark": ["track-benchmark", "--detector", "truth", "--data", str(tiny_sequences)]}[command]
    assert main([*argv, "--out", str(taken)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and f"--out {taken} is a file, not a folder: choose another --out" in err[0], err
    assert taken.read_text() == "not a folder"


def test_train_refuses_a_missing_init_before_the_run_folder_is_made(tiny_dataset: Path, tmp_path: Path,
                                                                    capsys) -> None:
    out = tmp_path / "run"
    argv = ["train", "--data", str(tiny_dataset), "--out", str(out), *TINY_TRAIN, "--init-from", str(tmp_path / "nope")]
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and f"{tmp_path / 'nope'}: no detector.json here or in best/" in err[0], err
    assert not out.exists()


def test_train_refuses_a_crop_larger_than_the_frames_before_the_run_folder_is_made(tiny_dataset: Path,
                                                                                   tmp_path: Path, capsys) -> None:
    out = tmp_path / "run"
    assert main(["train", "--data", str(tiny_dataset), "--out", str(out), *TINY_TRAIN, "--crop", "128"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and (f"--crop 128 is larger than the 64 px frames of --data {tiny_dataset}: use --crop 64 "
                              "at most, or a larger --image-size") in err[0], err
    assert not out.exists()


@pytest.mark.parametrize("device", ["cuda", "cuda:1"])
def test_train_on_cuda_without_a_gpu_is_one_line_and_no_folder(device: str, tmp_path: Path, capsys,
                                                                monkeypatch: pytest.MonkeyPatch) -> None:
    import torch

    monkeypatch.setattr(torch.cuda, "is_available", lambda: False)  # this machine, GPU or not, has none
    out = tmp_path / "run"
    assert main(["train", "--data", str(tmp_path / "D"), "--out", str(out), "--device", device]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and f"--device {device}: no CUDA GPU here (torch sees none): use --device cpu or auto" \
        in err[0], err
    assert not out.exists()


FULL_DISK = [
    # vision train: a disk that fills while it writes the second epoch's checkpoint or history (a traceback before);
    # the first epoch's last/ is whole, and the run goes on from it
    ("checkpoint", "MB free) to write last/train_state.json: its last epoch is whole in last/; free some space, then "
                   "go on with `python -m vision train --resume {out}`"),
    ("history.jsonl", "MB free) to write history.jsonl: its last epoch is whole in last/; free some space, then go "
                      "on with `python -m vision train --resume {out}`"),
]


@pytest.mark.slow
@pytest.mark.parametrize(("what", "fragment"), FULL_DISK, ids=[w for w, _ in FULL_DISK])
def test_a_full_disk_is_one_line_and_the_run_resumes(what: str, fragment: str, tiny_dataset: Path, tmp_path: Path,
                                                     monkeypatch: pytest.MonkeyPatch, capsys) -> None:
    def full() -> OSError:
        return OSError(errno.ENOSPC, "No space left on device")

    if what == "checkpoint":
        save = epoch_module.save_train_state

        def state(folder: Path, optimizer, scheduler, record: dict) -> None:
            save(folder, optimizer, scheduler, record)  # its files are written by now: the unit is not whole
            if record["epoch"] == 2:
                raise full()

        monkeypatch.setattr(epoch_module, "save_train_state", state)
    else:
        write = epoch_module.atomic_write

        def history(path: Path, text: str) -> None:
            if text.count("\n") == 2:
                with epoch_module.atomic_files(path):  # its temporary, written in part
                    raise full()
            write(path, text)

        monkeypatch.setattr(epoch_module, "atomic_write", history)
    out = tmp_path / "run"
    argv = ["train", "--data", str(tiny_dataset), "--out", str(out), *TINY_TRAIN, "--epochs", "2"]
    assert main(argv) == 2
    stderr = capsys.readouterr().err
    err = [line for line in stderr.splitlines() if line.startswith("error:")]  # the rest: progress bars
    assert len(err) == 1 and "Traceback" not in stderr and stderr.strip().endswith(err[0]), stderr
    assert err[0].startswith(f"error: no space left on the device of {out} (") and fragment.format(out=out) in err[0]
    assert json.loads((out / "last" / "train_state.json").read_text())["epoch"] == (1 if what == "checkpoint" else 2)
    monkeypatch.undo()
    assert main(["train", "--resume", str(out)]) == 0
    epochs = [json.loads(line)["epoch"] for line in (out / "history.jsonl").read_text().splitlines()]
    assert epochs == [1, 2]
    assert not list(out.rglob(".*"))  # no temporary left (nor the lock)
