"""The Detector under ONNX Runtime: same masks as torch, export on first use, clear errors."""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("onnxruntime")


@pytest.mark.slow
def test_onnxruntime_gives_the_torch_masks(tiny_run: Path, tiny_dataset: Path, tmp_path: Path) -> None:
    from vision.data import load_arrays, read_dataset
    from vision.detector import Detector
    from vision.onnx_backend import ONNX_NAME

    run = tmp_path / "run"
    shutil.copytree(tiny_run, run)
    rgbs, _ = load_arrays(read_dataset(tiny_dataset))
    ref = Detector.load(run, device="cpu", bf16=False, freeze=False)  # eager fp32: what is exported
    ort = Detector.load(run, device="cpu", backend="onnxruntime")
    assert ort.backend == "onnxruntime" and ref.backend == "torch"
    assert (run / "best" / ONNX_NAME).is_file()  # exported into the checkpoint on first use
    labels_ref, prob_ref = ref.segment(rgbs)
    labels_ort, prob_ort = ort.segment(rgbs)
    assert labels_ort.shape == labels_ref.shape
    assert np.mean(labels_ort == labels_ref) > 0.9995  # only float near-ties may flip
    assert np.abs(prob_ort - prob_ref).max() < 1e-3
    d_ref, d_ort = ref.detect_batch(rgbs), ort.detect_batch(rgbs)
    assert [d.ball_found for d in d_ref] == [d.ball_found for d in d_ort]


def test_an_unknown_backend_is_one_clear_error(tiny_run: Path) -> None:
    from armstrike import UserError
    from vision.detector import Detector

    with pytest.raises(UserError, match="unknown detector backend"):
        Detector.load(tiny_run, device="cpu", backend="tensorrt")


@pytest.mark.slow
def test_the_detector_mode_env_runs_the_onnx_network(tiny_run: Path, tmp_path: Path) -> None:
    from rl.evaluation.timing import bench_detector

    run = tmp_path / "run"
    shutil.copytree(tiny_run, run)
    assert bench_detector(8, 2, str(run), vec="dummy", backend="onnxruntime") > 0
    assert (run / "best" / "model.onnx").is_file()


@pytest.mark.slow
def test_an_export_of_other_weights_newer_than_the_weights_is_not_used(tiny_run: Path, tiny_dataset: Path,
                                                                        tmp_path: Path) -> None:
    import os
    import time

    import torch

    from vision.data import load_arrays, read_dataset
    from vision.detector import Detector
    from vision.hashing import weights_sha256
    from vision.onnx_backend import ONNX_NAME, export_onnx

    run = Path(shutil.copytree(tiny_run, tmp_path / "run"))
    rgbs, _ = load_arrays(read_dataset(tiny_dataset))
    ref = Detector.load(run, device="cpu", bf16=False, freeze=False)
    other = Detector.load(run, device="cpu", bf16=False, freeze=False)
    with torch.no_grad():  # another network: its weights negated
        for p in other.model.parameters():
            p.neg_()
    path = run / "best" / ONNX_NAME
    export_onnx(other.model, (64, 64), path, weights_sha256="0" * 64)
    later = time.time() + 100
    os.utime(path, (later, later))  # newer than model.safetensors: an mtime check would take it
    ort = Detector.load(run, device="cpu", backend="onnxruntime")
    assert ort.network.weights_sha256 == weights_sha256(run / "best" / "model.safetensors")
    labels_ref, _ = ref.segment(rgbs)
    labels_ort, _ = ort.segment(rgbs)
    assert np.mean(labels_ort == labels_ref) > 0.9995  # the checkpoint's own network, exported again


@pytest.mark.slow
@pytest.mark.parametrize("record", ["the genuine export's record beside it", "no record"])
def test_a_forged_export_claiming_these_weights_is_exported_again_not_run(record: str, tiny_run: Path,
                                                                        tiny_dataset: Path, tmp_path: Path) -> None:
    """Another network's model.onnx whose metadata names this checkpoint's weights is a label,
    not a tie: the record the checkpoint wrote (the file's hash and the weights') decides."""
    import torch

    from vision.data import load_arrays, read_dataset
    from vision.detector import Detector
    from vision.onnx_backend import ONNX_NAME, RECORD_SUFFIX, OnnxNetwork, export_onnx

    run = Path(shutil.copytree(tiny_run, tmp_path / "run"))
    rgbs, _ = load_arrays(read_dataset(tiny_dataset))
    ref = Detector.load(run, device="cpu", bf16=False, freeze=False)
    path = run / "best" / ONNX_NAME
    Detector.load(run, device="cpu", backend="onnxruntime")  # the genuine export and its record
    assert path.with_name(ONNX_NAME + RECORD_SUFFIX).is_file()
    other = Detector.load(run, device="cpu", bf16=False, freeze=False)
    with torch.no_grad():  # another network: its weights negated
        for p in other.model.parameters():
            p.neg_()
    export_onnx(other.model, (64, 64), path, weights_sha256=ref.weights_sha256)  # the forged label
    if record == "no record":
        path.with_name(ONNX_NAME + RECORD_SUFFIX).unlink()
    forged = path.read_bytes()
    assert OnnxNetwork(path).weights_sha256 == ref.weights_sha256  # what the file says of itself
    labels_ref, _ = ref.segment(rgbs)
    labels_forged, _ = Detector(other.model, other.config, other.device, False, False, OnnxNetwork(path),
                                "onnxruntime").segment(rgbs)
    assert np.mean(labels_forged == labels_ref) < 0.9  # a network that would tell
    ort = Detector.load(run, device="cpu", backend="onnxruntime")
    assert path.read_bytes() != forged  # exported again, not run
    labels_ort, _ = ort.segment(rgbs)
    assert np.mean(labels_ort == labels_ref) > 0.9995


def test_a_garbage_export_is_exported_again(tiny_run: Path, tmp_path: Path) -> None:
    from vision.detector import Detector
    from vision.hashing import weights_sha256
    from vision.onnx_backend import ONNX_NAME

    run = Path(shutil.copytree(tiny_run, tmp_path / "run"))
    (run / "best" / ONNX_NAME).write_bytes(b"not an onnx file")
    ort = Detector.load(run, device="cpu", backend="onnxruntime")
    assert ort.network.weights_sha256 == weights_sha256(run / "best" / "model.safetensors")
