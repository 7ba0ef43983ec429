"""Reads at the sensor's native resolution: the intrinsics carried over, the regions of interest,
the refined detections in the acquisition frame's pixels, the errors for a wrong set-up."""

from __future__ import annotations

from dataclasses import replace

import gymnasium as gym
import numpy as np
import pytest

import rl  # noqa: F401  (registers the ids)
from armstrike import UserError
from kinematics import project
from rl.perception.detectors import DetectorSpec, load_native_detector
from rl.perception.native import MAX_SHIFT_M, NativeReads, NativeSensor, native_intrinsics
from sim.levels import AIM_SCENE
from vision.types import Detection

AIM = "BucketStrikeAim-Detector-v0"


def _reset_errors_mm(seeds: range, **overrides: object) -> tuple[np.ndarray, np.ndarray]:
    """The ball's and the bucket's estimate errors in the table plane at reset, mm."""
    env = gym.make(AIM, detector="colour", **overrides)
    ball_err, bucket_err = [], []
    try:
        for seed in seeds:
            env.reset(seed=seed)
            ball, bucket, _ = env.unwrapped.truth()
            est = env.get_wrapper_attr("perception").filters[0].last  # type: ignore[attr-defined]
            ball_err.append(1e3 * np.linalg.norm(est.ball_xyz_world[:2] - ball[:2]))
            bucket_err.append(1e3 * np.linalg.norm(est.bucket_xyz_world[:2] - bucket[:2]))
    finally:
        env.close()
    return np.array(ball_err), np.array(bucket_err)


def test_native_intrinsics_of_the_nominal_camera_are_the_native_cameras() -> None:
    cam = AIM_SCENE.camera
    frame, native = replace(cam, width=128, height=128), replace(cam, width=512, height=512)
    np.testing.assert_allclose(native_intrinsics(frame.K, frame.K, native.K), native.K)
    # a told camera with another field of view: the native one projects the world 4x as far
    # from the principal point, as the same camera at 512 px does
    other = replace(cam, fov_deg=cam.fov_deg + 0.4)
    K = native_intrinsics(replace(other, width=128, height=128).K, frame.K, native.K)
    np.testing.assert_allclose(K, replace(other, width=512, height=512).K, atol=1e-9)


def test_native_reads_take_the_ball_error_at_reset_down() -> None:
    coarse, _ = _reset_errors_mm(range(8))
    fine, _ = _reset_errors_mm(range(8), sensor_px=512)
    assert np.median(fine) < 0.5 * np.median(coarse), (coarse, fine)
    assert np.max(fine) < 1.0


class _Fixed:
    """A window detector that finds the ball at one world point (or misses)."""

    def __init__(self, xyz: np.ndarray | None) -> None:
        self.xyz, self.calls = xyz, []

    def detect_windows(self, rgbs: np.ndarray, Ks: np.ndarray, Ts: np.ndarray, find_bucket: bool = False
                       ) -> list[Detection]:
        self.calls.append((rgbs.shape, find_bucket))
        nan2, nan3 = np.full(2, np.nan), np.full(3, np.nan)
        found = self.xyz is not None and not find_bucket
        xyz = self.xyz if found else nan3
        uv = project(xyz, Ks[0], Ts[0]) if found else nan2
        return [Detection(uv, xyz, found, nan2, nan3, False, 10.0, False, uv, 314.0) for _ in rgbs]


class _View:
    def __init__(self, native: NativeSensor, K: np.ndarray, T: np.ndarray) -> None:
        self.native, self.K, self.T_cam_world, self.window = native, K, T, None


def _setup(xyz: np.ndarray | None) -> tuple[NativeReads, _View, Detection, _Fixed]:
    frame, native = (replace(AIM_SCENE.camera, width=w, height=w) for w in (128, 512))
    sensor = NativeSensor(native.K, native.T_cam_world, 512, lambda box: np.zeros((box[3], box[2], 3), np.uint8))
    coarse_xyz = np.array([0.7, 0.05, 0.0])
    coarse = Detection(project(coarse_xyz, frame.K, frame.T_cam_world), coarse_xyz, True,
                       np.full(2, np.nan), np.full(3, np.nan), False, 2.5)
    det = _Fixed(xyz)
    return NativeReads(det, 64, 128), _View(sensor, frame.K, frame.T_cam_world), coarse, det


def test_a_native_read_gives_the_ball_in_the_acquisition_frames_pixels() -> None:
    xyz = np.array([0.7012, 0.0493, 0.0])
    reads, view, coarse, det = _setup(xyz)
    (fine,) = reads.refine([view], [coarse])
    np.testing.assert_allclose(fine.ball_xyz_world, xyz)
    np.testing.assert_allclose(fine.ball_uv_px, project(xyz, view.K, view.T_cam_world), atol=1e-9)
    np.testing.assert_allclose(fine.ball_uv_silhouette_px, fine.ball_uv_px, atol=1e-6)
    assert fine.ball_radius_px == pytest.approx(10.0 * view.K[0, 0] / view.native.K[0, 0])
    assert det.calls == [((1, 64, 64, 3), False)]  # the bucket was not found: no bucket read


def test_a_native_read_that_misses_keeps_the_acquisition_frames_detection() -> None:
    reads, view, coarse, _ = _setup(None)
    (kept,) = reads.refine([view], [coarse])
    assert kept is coarse


def test_a_native_read_far_from_the_acquisition_frames_is_taken_for_a_misread() -> None:
    reads, view, coarse, _ = _setup(np.array([0.7 + 1.2 * MAX_SHIFT_M, 0.05, 0.0]))
    (kept,) = reads.refine([view], [coarse])
    assert kept is coarse


def test_a_wrong_native_set_up_is_one_clear_error() -> None:
    with pytest.raises(UserError, match="native_detector"):
        load_native_detector(DetectorSpec("runs/some/vision"))
    with pytest.raises(UserError, match="exceed"):
        gym.make(AIM, detector="colour", sensor_px=128)


def test_the_trackers_windows_are_read_at_native_resolution() -> None:
    env = gym.make("BucketStrikeAim-Tracker-v0", detector="colour", sensor_px=512, native_window_px=64)
    base, renders, errors = env.unwrapped, [], []
    render = base.render_frame
    base.render_frame = lambda box=None, px=None: renders.append((box, px)) or render(box, px)  # type: ignore[method-assign]
    try:
        env.reset(seed=1)
        windows = 0
        for _ in range(8):
            _, _, _, _, info = env.step(np.array([0.0, 0.0, 0.3], np.float32))
            windows += info["window"]
            est = env.get_wrapper_attr("perception").filters[0].last  # type: ignore[attr-defined]
            errors.append(1e3 * np.linalg.norm(est.ball_xyz_world[:2] - base.truth()[0][:2]))
    finally:
        env.close()
    assert windows >= 6
    native = [box[2:] for box, px in renders if px == 512]  # the windows, and the full frames' reads
    assert native.count((64, 64)) >= windows
    assert not [box for box, px in renders if px is None and box is not None]  # no acquisition-frame window
    assert np.median(errors) < 0.3, errors  # the colour stand-in at 128 px: about 0.4 mm
