"""The frozen Detector: loads a tiny checkpoint, returns Detections, never raises on odd frames."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest
import torch

import vision
from armstrike import UserError
from vision.data import read_dataset, read_frame
from vision.model import bf16_supported
from vision.types import Detection, DetectorProtocol

pytestmark = pytest.mark.slow


def test_importing_vision_types_does_not_import_torch() -> None:
    import subprocess
    import sys

    code = "import sys, vision, vision.types; assert 'torch' not in sys.modules"
    assert subprocess.run([sys.executable, "-c", code], check=False).returncode == 0


def test_detect_and_detect_batch_return_detections(tiny_run: Path, tiny_dataset: Path) -> None:
    det = vision.Detector.load(tiny_run, device="cpu")
    assert isinstance(det, DetectorProtocol)
    assert not det.model.training
    index = read_dataset(tiny_dataset)
    rgbs = np.stack([read_frame(index, i)[0] for i in range(3)])
    one = det.detect(rgbs[0])
    assert isinstance(one, Detection)
    assert one.ball_uv_px.shape == (2,) and one.ball_xyz_world.shape == (3,)
    assert one.bucket_uv_px.shape == (2,) and one.bucket_xyz_world.shape == (3,)
    K = np.array([f["K"] for f in index.frames[:3]])
    T = np.array([f["T_cam_world"] for f in index.frames[:3]])
    many = det.detect_batch(rgbs, K, T)
    assert len(many) == 3
    for d in many:
        assert d.ball_found == bool(np.all(np.isfinite(d.ball_xyz_world)))
        if d.ball_found:
            assert d.ball_xyz_world[2] == pytest.approx(0.0)
        if d.bucket_found:
            assert d.bucket_xyz_world[2] == pytest.approx(-0.04)


def test_frames_without_a_ball_do_not_raise(tiny_run: Path) -> None:
    det = vision.Detector.load(tiny_run / "best", device="cpu", bf16=False)
    for frame in (np.zeros((64, 64, 3), np.uint8), np.full((64, 64, 3), 255, np.uint8)):
        d = det.detect(frame)
        assert d.ball_found in (False, True)
        if not d.ball_found:
            assert np.all(np.isnan(d.ball_xyz_world))


def test_bad_input_shapes_are_value_errors(tiny_run: Path) -> None:
    det = vision.Detector.load(tiny_run, device="cpu")
    with pytest.raises(ValueError, match="uint8"):
        det.detect_batch(np.zeros((2, 64, 64, 3), np.float32))
    with pytest.raises(ValueError, match="camera matrix"):
        det.detect_batch(np.zeros((2, 64, 64, 3), np.uint8), K=np.eye(3)[None].repeat(3, 0))


def test_broken_checkpoints_are_user_errors(tiny_run: Path, tmp_path: Path) -> None:
    with pytest.raises(UserError, match="detector.json"):
        vision.Detector.load(tmp_path)
    bad = Path(shutil.copytree(tiny_run / "best", tmp_path / "classes"))
    doc = json.loads((bad / "detector.json").read_text())
    doc["classes"] = doc["classes"][:3]
    (bad / "detector.json").write_text(json.dumps(doc))
    with pytest.raises(UserError, match="classes"):
        vision.Detector.load(bad)
    corrupt = Path(shutil.copytree(tiny_run / "best", tmp_path / "corrupt"))
    (corrupt / "model.safetensors").write_bytes(b"not a safetensors file")
    with pytest.raises(UserError, match="model.safetensors"):
        vision.Detector.load(corrupt)


@pytest.mark.parametrize("bf16", [False, pytest.param(True, marks=pytest.mark.skipif(
    not bf16_supported(torch.device("cpu")),
    reason="bf16 is emulated on this CPU (no AVX512-BF16 or AMX): the Detector never picks it here"))])
def test_frozen_network_agrees_with_the_eager_one(tiny_run: Path, tiny_dataset: Path, bf16: bool) -> None:
    """The traced network gives the eager one's probabilities: exactly in fp32, within bf16's
    rounding where bf16 is native (the probe the Detector uses to pick it)."""
    index = read_dataset(tiny_dataset)
    rgbs = np.stack([read_frame(index, i)[0] for i in range(4)])
    frozen = vision.Detector.load(tiny_run, device="cpu", bf16=bf16, freeze=True)
    eager = vision.Detector.load(tiny_run, device="cpu", bf16=bf16, freeze=False)
    labels_f, prob_f = frozen.segment(rgbs)
    labels_e, prob_e = eager.segment(rgbs)
    assert frozen._frozen[(bf16, 64, 64)] is not frozen.model  # it really was traced (per shape)
    assert np.mean(labels_f == labels_e) > 0.99
    np.testing.assert_allclose(prob_f, prob_e, atol=0.05 if bf16 else 1e-4)


def test_detector_exposes_its_training_sets_randomisation(tiny_run: Path, tiny_dataset: Path,
                                                          tmp_path: Path) -> None:
    manifest = json.loads((tiny_dataset / "dataset.json").read_text())
    det = vision.Detector.load(tiny_run, device="cpu")
    assert det.randomization == {"preset": "full", "config": manifest["config"]["randomization"]}
    det.randomization["config"]["max_distractors"] = 99  # a copy: the detector's own stays put
    assert det.randomization["config"]["max_distractors"] == manifest["config"]["randomization"]["max_distractors"]
    old = Path(shutil.copytree(tiny_run / "best", tmp_path / "old"))  # written before the key existed
    doc = json.loads((old / "detector.json").read_text())
    del doc["randomization"]
    (old / "detector.json").write_text(json.dumps(doc))
    assert vision.Detector.load(old, device="cpu").randomization is None


def test_bf16_is_picked_only_where_the_kernels_run_it_natively(monkeypatch: pytest.MonkeyPatch) -> None:
    """Capping the kernels (``ATEN_CPU_CAPABILITY=avx2`` or ``ONEDNN_MAX_CPU_ISA=AVX2``) makes
    bf16 emulated, so the probe says no even on a CPU with AMX."""
    import vision.model as model

    cpu = torch.device("cpu")
    monkeypatch.setattr(torch.cpu, "_is_amx_tile_supported", lambda: True)
    monkeypatch.setattr(model, "cpu_capability", lambda: "AVX512")
    monkeypatch.delenv("ONEDNN_MAX_CPU_ISA", raising=False)
    assert model.bf16_supported(cpu)
    monkeypatch.setenv("ONEDNN_MAX_CPU_ISA", "AVX2")
    assert not model.bf16_supported(cpu)
    monkeypatch.setenv("ONEDNN_MAX_CPU_ISA", "AVX512_CORE_AMX")
    assert model.bf16_supported(cpu)
    monkeypatch.setattr(model, "cpu_capability", lambda: "AVX2")
    assert not model.bf16_supported(cpu)
    report = model.precision_report(cpu)
    assert report["bf16_native"] is False and report["aten_cpu_capability"] == "AVX2"
