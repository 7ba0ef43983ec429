"""The tracker's per-frame geometry helpers give what the plain numpy forms give, bit for bit."""

from __future__ import annotations

import numpy as np
import pytest

from kinematics.camera import CameraConfig, PinholeCamera, window_intrinsics
from vision.ball_fit import _moments, sphere_centre_uv
from vision.types import all_finite

CAM = CameraConfig()


@pytest.mark.parametrize("values", [[0.0, 1.0], [np.nan, 1.0], [1.0, np.inf], [-np.inf, 2.0, 3.0], [1e308, -1e-308, 0.0]])
def test_all_finite_is_numpys(values: list[float]) -> None:
    a = np.array(values)
    assert all_finite(a) == bool(np.all(np.isfinite(a)))


def test_moments_match_the_indices_form() -> None:
    rng = np.random.default_rng(0)
    for shape in [(32, 32), (17, 23), (32, 32)]:  # a shape seen before reuses its grid
        w = rng.random(shape) * (rng.random(shape) > 0.5)
        vs, us = np.indices(shape)
        total = float(w.sum())
        uv, area = _moments(w)
        assert area == total
        assert np.array_equal(uv, [(w * us).sum() / total, (w * vs).sum() / total])
    uv, area = _moments(np.zeros((4, 4)))
    assert area == 0.0 and np.isnan(uv).all()


def _sphere_centre_uv_reference(uv: np.ndarray, z: float, r: float, K: np.ndarray, cam: PinholeCamera) -> np.ndarray:
    """The loop as first written (np.linalg.norm, one tan and cos per angle)."""
    xn = np.array([(uv[0] - K[0, 2]) / K[0, 0], (uv[1] - K[1, 2]) / K[1, 1]])
    rho_c = float(np.hypot(*xn))
    azimuth, theta = xn / rho_c, np.arctan(rho_c)
    for _ in range(3):
        xn_i = azimuth * np.tan(theta)
        p = cam.unproject(np.array([K[0, 0] * xn_i[0] + K[0, 2], K[1, 1] * xn_i[1] + K[1, 2]]), z)
        alpha = np.arcsin(min(r / np.linalg.norm(p - cam.position_world), 0.99))
        g = 0.5 * (np.tan(theta + alpha) + np.tan(theta - alpha)) - rho_c
        dg = 0.5 * (1 / np.cos(theta + alpha) ** 2 + 1 / np.cos(theta - alpha) ** 2)
        theta -= g / dg
    xn_c = azimuth * np.tan(theta)
    return np.array([K[0, 0] * xn_c[0] + K[0, 2], K[1, 1] * xn_c[1] + K[1, 2]])


def test_sphere_centre_uv_is_bit_for_bit_the_reference() -> None:
    rng = np.random.default_rng(1)
    for _ in range(200):
        K = window_intrinsics(CAM.K, (int(rng.integers(0, 96)), int(rng.integers(0, 96)), 32, 32))
        cam = PinholeCamera(K, CAM.T_cam_world)
        uv = rng.uniform(0, 32, 2)
        got = sphere_centre_uv(uv, 0.0, 0.025, K, CAM.T_cam_world, camera=cam)
        assert np.array_equal(got, _sphere_centre_uv_reference(uv, 0.0, 0.025, K, cam))
