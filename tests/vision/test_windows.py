"""Windows around the ball (the locked tracker's fast path): native scale, the window's K,
ball-only analyses, one frozen network per shape, and the ONNX export's dynamic size."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest
import torch

from kinematics import clamp_window, window_intrinsics
from vision.data import camera_arrays, load_arrays, read_dataset
from vision.detector import Detector, analyse_frame
from vision.model import to_input

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def frames(tiny_dataset: Path) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """RGB ``(N, 64, 64, 3)``, masks, K, T_cam_world and the true ball pixel of frames whose ball is whole."""
    index = read_dataset(tiny_dataset)
    rgbs, masks = load_arrays(index)
    K, T = camera_arrays(index)
    uv = np.array([f["ball_uv_px"] for f in index.frames])
    keep = np.array([f["ball_in_view"] and f["ball_visible_fraction"] > 0.9 for f in index.frames])
    assert keep.sum() >= 4
    return rgbs[keep], masks[keep], K[keep], T[keep], uv[keep]


def _cut(images: np.ndarray, uv: np.ndarray, size: int, shift: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Windows ``(N, size, size, ...)`` around ``uv + shift`` and their boxes ``(N, 4)``."""
    h, w = images.shape[1:3]
    boxes = np.array([clamp_window(p + s, (size, size), (w, h)) for p, s in zip(uv, shift, strict=True)])
    return np.stack([im[v0:v0 + bh, u0:u0 + bw] for im, (u0, v0, bw, bh) in zip(images, boxes, strict=True)]), boxes


def test_the_windows_camera_gives_the_full_frames_world_position(eager: Detector, frames,
                                                                  monkeypatch: pytest.MonkeyPatch) -> None:
    """Geometry alone (true masks in place of the network's): a window with its K is the
    same pinhole camera."""
    rgbs, masks, K, T, uv = frames
    scene = eager.config
    shift = np.random.default_rng(0).integers(-5, 6, size=uv.shape)
    cut, boxes = _cut(masks, uv, 32, shift)
    Kw = window_intrinsics(K, boxes)
    monkeypatch.setattr(eager, "segment_windows", lambda _: (cut, (cut == 3).astype(np.float32)))
    analyses = eager.analyse_windows(_cut(rgbs, uv, 32, shift)[0], Kw, T)
    for i in range(len(cut)):
        full = analyse_frame(masks[i], (masks[i] == 3).astype(np.float32), K[i], T[i], scene)
        win = analyses[i]
        assert full.detection.ball_found and win.detection.ball_found
        np.testing.assert_allclose(win.detection.ball_xyz_world, full.detection.ball_xyz_world, atol=1e-9)
        np.testing.assert_allclose(win.detection.ball_uv_px + boxes[i, :2], full.detection.ball_uv_px, atol=1e-9)
        assert not win.detection.bucket_found and np.all(np.isnan(win.detection.bucket_xyz_world))
        # the frame's K in place of the window's puts the ball somewhere else entirely
        wrong = analyse_frame(cut[i], (cut[i] == 3).astype(np.float32), K[i], T[i], scene, find_bucket=False)
        if np.any(boxes[i, :2] != 0):
            assert np.linalg.norm(wrong.detection.ball_xyz_world - full.detection.ball_xyz_world) > 0.003


@pytest.fixture(scope="module")
def eager(tiny_run: Path) -> Detector:
    """The tiny detector, fp32 and eager (no tracing: quick to run on small inputs)."""
    return Detector.load(tiny_run, device="cpu", bf16=False, freeze=False)


def _reference(det: Detector, crops: np.ndarray) -> np.ndarray:
    """The network's labels on the crops as they are (no resize, no padding), by hand."""
    with torch.inference_mode():
        x = to_input(torch.from_numpy(crops), det._mean, det._std)
        return det.model(x).argmax(1).numpy()


def test_windows_run_at_native_scale(eager: Detector, frames) -> None:
    rgbs, _, _, _, uv = frames
    cut, _ = _cut(rgbs, uv, 32, np.zeros_like(uv))
    labels, prob = eager.segment_windows(cut)
    assert labels.shape == prob.shape == (len(cut), 32, 32)
    assert np.mean(labels == _reference(eager, cut)) > 0.999  # a window resized to the input size fails
    padded, _ = _cut(rgbs, uv, 48, np.zeros_like(uv))  # not a multiple of 32: padded, then cut back
    labels48, prob48 = eager.segment_windows(padded)
    assert labels48.shape == (len(cut), 48, 48) and np.all((prob48 >= 0) & (prob48 <= 1))
    # the window's inner part, 16 px from the padding, is what the 64 px network computes there
    ref = _reference(eager, np.pad(padded, ((0, 0), (0, 16), (0, 16), (0, 0)), mode="edge"))
    assert np.mean(labels48 == ref[:, :48, :48]) > 0.999


def test_a_whole_frame_window_is_the_full_frame_less_the_bucket(eager: Detector, frames) -> None:
    rgbs, _, K, T, _ = frames
    full = eager.analyse_batch(rgbs, K, T)
    win = eager.analyse_windows(rgbs, window_intrinsics(K, (0, 0, 64, 64)), T)
    for a, b in zip(full, win, strict=True):
        assert not b.detection.bucket_found and np.all(np.isnan(b.detection.bucket_xyz_world))
        assert a.detection.ball_found == b.detection.ball_found
        np.testing.assert_array_equal(a.detection.ball_xyz_world, b.detection.ball_xyz_world)
        if b.detection.ball_found:  # no paper baseline in a window: no Hough, the equal-area radius
            assert np.all(np.isnan(b.ball_xyz_hough)) and np.all(np.isfinite(a.ball_xyz_hough))
            assert b.detection.ball_radius_px == pytest.approx(np.sqrt(b.detection.ball_area_px / np.pi))


def test_one_frozen_network_per_window_shape(tiny_run: Path, frames) -> None:
    """A trace is specialised to its input's shape: each window size gets its own."""
    rgbs, _, _, _, uv = frames
    det = Detector.load(tiny_run, device="cpu", bf16=False)
    torch.manual_seed(0)
    small = torch.nn.Sequential(torch.nn.Conv2d(3, 5, 3, padding=1), torch.nn.BatchNorm2d(5)).eval()
    det.model = small  # a small fully convolutional stand-in: quick to trace and freeze
    for size in (32, 64, 32):
        cut, _ = _cut(rgbs[:3], uv[:3], size, np.zeros_like(uv[:3]))
        labels, prob = det.segment_windows(cut)
        with torch.inference_mode():
            logits = small(to_input(torch.from_numpy(cut), det._mean, det._std))
        np.testing.assert_array_equal(labels, logits.argmax(1).numpy())
        np.testing.assert_allclose(prob, torch.softmax(logits, 1)[:, 3].numpy(), atol=1e-5)
    assert sorted(det._frozen) == [(False, 32, 32), (False, 64, 64)]
    assert all(isinstance(net, torch.jit.ScriptModule) for net in det._frozen.values())


def test_bad_windows_are_value_errors(eager: Detector) -> None:
    with pytest.raises(ValueError, match="uint8"):
        eager.analyse_windows(np.zeros((2, 32, 32, 3), np.float32), np.eye(3))
    with pytest.raises(ValueError, match="camera matrix"):
        eager.analyse_windows(np.zeros((2, 32, 32, 3), np.uint8), np.eye(3)[None].repeat(3, 0))


def test_onnx_windows_match_torch(tiny_run: Path, eager: Detector, frames, tmp_path: Path) -> None:
    pytest.importorskip("onnxruntime")

    rgbs, _, _, _, uv = frames
    run = Path(shutil.copytree(tiny_run, tmp_path / "run"))
    ort = Detector.load(run, device="cpu", backend="onnxruntime")
    for size in (32, 64):
        cut, _ = _cut(rgbs, uv, size, np.zeros_like(uv))
        labels_ref, prob_ref = eager.segment_windows(cut)
        labels_ort, prob_ort = ort.segment_windows(cut)
        assert np.mean(labels_ort == labels_ref) > 0.9995
        assert np.abs(prob_ort - prob_ref).max() < 1e-3
    labels_ref, _ = eager.segment(rgbs)  # full frames still run through the same file
    labels_ort, _ = ort.segment(rgbs)
    assert np.mean(labels_ort == labels_ref) > 0.9995


def test_an_export_is_used_only_where_its_record_ties_it_to_the_weights(tmp_path: Path,
                                                                        monkeypatch: pytest.MonkeyPatch) -> None:
    import hashlib
    import json
    import os
    import time

    from armstrike import UserError
    from vision import onnx_backend
    from vision.checkpoint import CHECKPOINT_FORMAT, CHECKPOINT_VERSION

    class Network:  # stands in for ONNX Runtime: the file's text is the hash it says it records
        def __init__(self, path: Path, threads: int | None = None) -> None:
            text = Path(path).read_text()
            if text == "garbage":
                raise UserError(f"cannot load {path}")
            self.path, self.weights_sha256 = Path(path), text or None

    exported: list[str] = []

    def export(model, size, path, weights_sha256=None) -> Path:
        exported.append(Path(path).name)
        Path(path).write_text(weights_sha256 or "")
        return Path(path)

    monkeypatch.setattr(onnx_backend, "OnnxNetwork", Network)
    monkeypatch.setattr(onnx_backend, "export_onnx", export)
    monkeypatch.setattr(onnx_backend, "_ort", lambda: None)
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "cache"))
    folder = tmp_path / "best"
    folder.mkdir()
    (folder / "model.safetensors").write_bytes(b"weights")
    (folder / "detector.json").write_text(json.dumps({"format": CHECKPOINT_FORMAT,
                                                      "format_version": CHECKPOINT_VERSION}))
    digest = hashlib.sha256(b"weights").hexdigest()
    onnx_file = folder / onnx_backend.ONNX_NAME
    record = folder / (onnx_backend.ONNX_NAME + onnx_backend.RECORD_SUFFIX)

    def load(where: Path = folder) -> Path:
        weights = hashlib.sha256((where / "model.safetensors").read_bytes()).hexdigest()  # as the loader hashes them
        return onnx_backend.load_onnx(where, None, (64, 64), weights).path  # type: ignore[arg-type]

    onnx_file.write_text(digest)  # a file that names these weights, with no record: exported again
    assert load() == onnx_file and exported == ["model.onnx"]
    assert json.loads(record.read_text())["weights_sha256"] == digest
    assert load() == onnx_file and len(exported) == 1  # tied by its record: used as it is
    onnx_file.write_text("f" * 64)  # another network's export, newer than the weights: not used
    os.utime(onnx_file, (time.time() + 100, time.time() + 100))
    assert load() == onnx_file and len(exported) == 2 and onnx_file.read_text() == digest
    onnx_file.write_text(digest + "\n")  # another file that claims these weights, beside their record
    assert load() == onnx_file and len(exported) == 3 and onnx_file.read_text() == digest
    onnx_file.write_text("garbage")  # not a model at all: exported again
    assert load() == onnx_file and len(exported) == 4
    record.write_text(json.dumps(json.loads(record.read_text()) | {"onnx_sha256": hashlib.sha256(
        b"garbage").hexdigest()}))  # a record that names a file onnxruntime cannot load: exported again
    onnx_file.write_text("garbage")
    assert load() == onnx_file and len(exported) == 5 and onnx_file.read_text() == digest

    onnx_file.write_text("f" * 64)  # a read-only folder: the cache's copy, keyed by the weights' hash
    monkeypatch.setattr(onnx_backend.os, "access", lambda path, mode: False)
    cached = tmp_path / "cache" / "armstrike" / "onnx" / f"{digest[:32]}.onnx"
    assert load() == cached and len(exported) == 6
    assert json.loads(cached.with_name(cached.name + ".json").read_text())["weights_sha256"] == digest
    other = Path(shutil.copytree(folder, tmp_path / "elsewhere"))  # the same weights in another folder
    assert load(other) == cached and len(exported) == 6
    cached.write_text(digest + "\n")  # the cache's copy is checked as the folder's is
    assert load() == cached and len(exported) == 7 and cached.read_text() == digest
    (folder / "model.safetensors").write_bytes(b"new weights")  # new weights never meet the old copy
    assert load() != cached


def test_a_window_network_segments_the_windows_and_the_geometry_stays(tiny_run: Path, frames,
                                                                     tmp_path: Path) -> None:
    from armstrike import UserError

    rgbs, _, K, T, uv = frames
    wins, boxes = _cut(rgbs, uv, 32, np.zeros((len(uv), 2)))
    Kw = np.stack([window_intrinsics(k, b) for k, b in zip(K, boxes, strict=True)])
    plain = Detector.load(tiny_run, device="cpu", freeze=False)
    other = Detector.load(tiny_run, device="cpu", freeze=False)
    with torch.no_grad():  # a different network: its weights negated
        for p in other.model.parameters():
            p.neg_()
    both = Detector.load(tiny_run, device="cpu", freeze=False).use_for_windows(other)
    assert np.array_equal(both.segment_windows(wins)[0], other.segment_windows(wins)[0])
    assert np.array_equal(both.segment(rgbs)[0], plain.segment(rgbs)[0])  # full frames: its own network
    got, want = both.detect_windows(wins, Kw, T), other.detect_windows(wins, Kw, T)
    assert [d.ball_found for d in got] == [d.ball_found for d in want]
    for g, w in zip(got, want, strict=True):
        np.testing.assert_array_equal(g.ball_xyz_world, w.ball_xyz_world)
    loaded = Detector.load(tiny_run, device="cpu", window=tiny_run)
    assert loaded.window_network is not None and loaded.window_network.window_network is None
    small = shutil.copytree(tiny_run / "best", tmp_path / "small")
    doc = json.loads((small / "detector.json").read_text())
    doc["camera"] |= {"width": 32, "height": 32}  # a detector of 32 px frames: another pixel scale
    (small / "detector.json").write_text(json.dumps(doc))
    with pytest.raises(UserError, match="window network"):
        plain.use_for_windows(Detector.load(small, device="cpu"))
