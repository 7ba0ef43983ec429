"""Tiny training runs: the loss goes down, checkpoints describe themselves, resume is exact."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from safetensors.numpy import load_file

from armstrike import UserError, commit, cpu_model
from vision.config import DetectorTrainArgs
from vision.train import train

pytestmark = pytest.mark.slow


def test_training_lowers_the_loss_and_writes_self_describing_checkpoints(tiny_run: Path) -> None:
    history = [json.loads(line) for line in (tiny_run / "history.jsonl").read_text().splitlines()]
    assert len(history) == 2
    assert history[-1]["train_loss"] < history[0]["train_loss"]
    config = json.loads((tiny_run / "best" / "detector.json").read_text())
    assert [c["name"] for c in config["classes"]] == ["background", "table", "arm", "ball", "bucket"]
    assert config["input_size"] == [64, 64]
    assert len(config["dataset"]["manifest_sha256"]) == 64
    assert np.array(config["camera"]["K"]).shape == (3, 3)
    assert config["ball_centre_z_world"] == pytest.approx(0.0)
    assert config["bucket_rim_z_world"] == pytest.approx(-0.04)
    assert (tiny_run / "last" / "train_state.safetensors").exists()
    run = json.loads((tiny_run / "config.json").read_text())  # the options and what they ran on
    assert run["epochs"] == 2 and run["cpu"] == cpu_model() and run["commit"] == commit()


def _args(data: Path, out: Path, **kw) -> DetectorTrainArgs:
    return DetectorTrainArgs(**dict(data=data, out=out, epochs=2, batch_size=4, val_fraction=0.25, max_frames=12,
                            augment=1.0, crop=32, tensorboard=False, keep_epochs=False, seed=3) | kw)


def test_resume_continues_exactly(tiny_dataset: Path, tmp_path: Path) -> None:
    train(_args(tiny_dataset, tmp_path / "straight"))
    train(_args(tiny_dataset, tmp_path / "split", stop_after=1))
    assert json.loads((tmp_path / "split" / "last" / "detector.json").read_text())["epoch"] == 1
    train(DetectorTrainArgs(resume=tmp_path / "split"))
    a = load_file(str(tmp_path / "straight" / "last" / "model.safetensors"))
    b = load_file(str(tmp_path / "split" / "last" / "model.safetensors"))
    assert a.keys() == b.keys()
    worst = max(float(np.abs(a[k].astype(float) - b[k].astype(float)).max()) for k in a)
    assert worst < 1e-4


def test_a_resume_cuts_the_tensorboard_events_a_killed_run_logged_after_its_last_epoch(tiny_dataset: Path,
                                                                                      tmp_path: Path) -> None:
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator
    from torch.utils.tensorboard import SummaryWriter

    run = tmp_path / "split"
    train(_args(tiny_dataset, run, epochs=3, stop_after=1, tensorboard=True))
    with SummaryWriter(str(run / "tb")) as writer:  # as a run killed in epoch 3, after last/ held epoch 1, leaves it
        for step in range(2, 5):
            writer.add_scalar("losses/train", 9.0, step)
        writer.add_scalar("eval/miou", 0.0, 2)
    train(DetectorTrainArgs(resume=run))
    acc = EventAccumulator(str(run / "tb"))
    acc.Reload()
    loss, miou = ([e.step for e in acc.Scalars(tag)] for tag in ("losses/train", "eval/miou"))
    assert loss == list(range(6)) and miou == [1, 2, 3]  # 2 batches an epoch, each step once
    assert 9.0 not in [e.value for e in acc.Scalars("losses/train")]


def test_bad_training_arguments_are_user_errors(tiny_dataset: Path, tmp_path: Path) -> None:
    with pytest.raises(UserError, match="--data is required"):
        train(DetectorTrainArgs(out=tmp_path / "x"))
    with pytest.raises(UserError, match="config.json"):
        train(DetectorTrainArgs(resume=tmp_path / "nothing-here"))
    with pytest.raises(UserError, match="--crop"):
        train(DetectorTrainArgs(data=tiny_dataset, out=tmp_path / "y", crop=48))


def test_init_starts_from_a_checkpoints_weights(tiny_run: Path, tiny_dataset: Path, tmp_path: Path) -> None:
    out = tmp_path / "ft"
    train(DetectorTrainArgs(data=tiny_dataset, out=out, init=tiny_run, epochs=1, batch_size=4, val_fraction=0.25,
                    max_frames=8, lr=1e-9, augment=0.0, tensorboard=False, keep_epochs=False))
    a = load_file(str(tiny_run / "best" / "model.safetensors"))
    b = load_file(str(out / "last" / "model.safetensors"))
    conv = next(k for k in a if k.endswith("conv1.weight"))
    assert np.allclose(a[conv], b[conv], atol=1e-6)  # a vanishing lr keeps the initial weights


def test_checkpoint_records_the_training_sets_randomisation(tiny_run: Path, tiny_dataset: Path) -> None:
    manifest = json.loads((tiny_dataset / "dataset.json").read_text())
    config = json.loads((tiny_run / "best" / "detector.json").read_text())
    assert config["randomization"] == {"preset": "full", "config": manifest["config"]["randomization"]}
    assert config["randomization"]["config"]["ball_radii"] == [0.023, 0.024, 0.025, 0.026, 0.027]


def test_a_manifest_without_randomisation_gives_a_config_without_it(tiny_dataset: Path) -> None:
    import dataclasses

    from vision.data import read_dataset
    from vision.train import detector_config, training_randomization

    index = read_dataset(tiny_dataset)
    assert training_randomization(index) is not None
    old = {k: v for k, v in index.manifest["config"].items() if k not in ("preset", "randomization")}
    index = dataclasses.replace(index, manifest=index.manifest | {"config": old})
    assert training_randomization(index) is None
    assert "randomization" not in detector_config(index, 64)


def test_sequence_frames_join_the_training_set_and_the_checkpoint_says_so(
        tiny_dataset: Path, tiny_sequences: Path, tmp_path: Path) -> None:
    from vision.sequences import read_sequences
    from vision.train import read_training_set

    episodes = read_sequences(tiny_sequences).episodes
    every = read_training_set(tiny_sequences, 1)
    thinned = read_training_set(tiny_sequences, 4)
    assert len(every) == sum(len(e) for e in episodes)
    assert len(thinned) == sum(len(e.frames[::4]) for e in episodes)
    assert [f["t"] for f in thinned.frames[:2]] == [0, 4]
    assert len(read_training_set(tiny_dataset)) == 16  # a frame dataset reads as it is
    out = tmp_path / "mixed"
    train(_args(tiny_dataset, out, extra_data=(tiny_sequences,), seq_stride=20, epochs=1, encoder_depth=4))
    config = json.loads((out / "last" / "detector.json").read_text())
    [extra] = config["extra_datasets"]
    assert extra["format"] == "armstrike-sequences" and extra["frames"] == len(read_training_set(tiny_sequences, 20))
    assert config["encoder_depth"] == 4
    history = json.loads((out / "history.jsonl").read_text().splitlines()[-1])
    assert history["frames"] == (9 + extra["frames"]) // 4 * 4  # 12 frames less 3 held out, plus the sequences'
    from vision.detector import Detector

    det = Detector.load(out, device="cpu")
    labels, _ = det.segment_windows(np.zeros((2, 32, 32, 3), np.uint8))
    assert labels.shape == (2, 32, 32)
    # a shallower network starts from the stages it shares with a full one
    shallow = tmp_path / "shallow"
    train(_args(tiny_dataset, shallow, init=out, encoder_depth=3, epochs=1, lr=1e-9, augment=0.0))
    a = load_file(str(out / "last" / "model.safetensors"))
    b = load_file(str(shallow / "last" / "model.safetensors"))
    assert np.allclose(a["encoder.layer2.0.conv1.weight"], b["encoder.layer2.0.conv1.weight"], atol=1e-6)
    decoder = [k for k in b if k.startswith("decoder.blocks.0.") and k.endswith("weight")]
    assert decoder and not any(k in a and a[k].shape == b[k].shape for k in decoder)  # other widths: afresh


def test_a_mobilenet_window_network_trains_records_its_encoder_and_loads(tiny_dataset: Path, tmp_path: Path) -> None:
    from vision.detector import Detector

    out = tmp_path / "mnv2"
    train(_args(tiny_dataset, out, encoder="mobilenet_v2", encoder_depth=3, epochs=1, crop=32))
    config = json.loads((out / "last" / "detector.json").read_text())
    assert (config["encoder"], config["encoder_depth"]) == ("mobilenet_v2", 3)
    det = Detector.load(out, device="cpu")
    assert type(det.model.encoder).__name__ == "MobileNetV2Encoder"
    labels, _ = det.segment_windows(np.zeros((2, 32, 32, 3), np.uint8))
    assert labels.shape == (2, 32, 32)
    with pytest.raises(UserError, match="--encoder"):
        train(_args(tiny_dataset, tmp_path / "z", encoder="vgg11"))
    with pytest.raises(UserError, match="--decoder-channels 16 8: give 3 positive widths"):
        train(_args(tiny_dataset, tmp_path / "z", encoder_depth=3, decoder_channels=(16, 8)))
    narrow = tmp_path / "narrow"  # a narrower decoder: recorded, and rebuilt by the reader
    train(_args(tiny_dataset, narrow, encoder="mobilenet_v2", encoder_depth=3, decoder_channels=(16, 8, 8),
                epochs=1, crop=32))
    assert json.loads((narrow / "last" / "detector.json").read_text())["decoder_channels"] == [16, 8, 8]
    small = Detector.load(narrow, device="cpu")
    assert small.model.segmentation_head[0].in_channels == 8
    assert small.segment_windows(np.zeros((1, 32, 32, 3), np.uint8))[0].shape == (1, 32, 32)
    config["encoder"] = "vgg11"  # a checkpoint naming an encoder this version does not know
    (out / "last" / "detector.json").write_text(json.dumps(config))
    with pytest.raises(UserError, match="encoder 'vgg11'"):
        Detector.load(out / "last", device="cpu")


def test_bad_extra_data_is_a_user_error(tiny_dataset: Path, tmp_path: Path) -> None:
    with pytest.raises(UserError, match="dataset"):
        train(_args(tiny_dataset, tmp_path / "z", extra_data=(tmp_path / "missing",)))
    with pytest.raises(UserError, match="--encoder-depth"):
        train(_args(tiny_dataset, tmp_path / "z", encoder_depth=2))


@pytest.mark.parametrize("before", ["an empty folder", "a finished run"])
def test_a_new_run_goes_into_an_empty_folder_or_replaces_a_run_with_overwrite(before: str, tiny_run: Path,
                                                                              tiny_dataset: Path,
                                                                              tmp_path: Path) -> None:
    import shutil

    out = tmp_path / "run"
    if before == "an empty folder":
        out.mkdir()
    else:
        shutil.copytree(tiny_run, out)
        (out / "epochs" / "epoch-009").mkdir(parents=True)  # as if kept by the old run
        (out / "epochs" / "epoch-009" / "model.safetensors").write_bytes(b"old")
    train(_args(tiny_dataset, out, epochs=1, keep_epochs=True, overwrite=before != "an empty folder"))
    history = [json.loads(line) for line in (out / "history.jsonl").read_text().splitlines()]
    assert [h["epoch"] for h in history] == [1]  # not the old run's epochs 1, 2 and then 1 again
    assert [p.name for p in (out / "epochs").iterdir()] == ["epoch-001"]
    assert json.loads((out / "best" / "detector.json").read_text())["epoch"] == 1
