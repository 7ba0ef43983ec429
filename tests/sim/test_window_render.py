"""Window renders: an off-centre frustum whose pixels are the full frame's, at a fraction of its cost."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from kinematics import CameraConfig, clamp_window, inverse, project
from sim import CLASS_IDS, World, render, render_window

CAM = dataclasses.replace(CameraConfig(), width=64, height=64)
BALL = np.array([0.74, 0.05, 0.0])


@pytest.fixture(scope="module")
def scene() -> World:
    with World() as w:
        w.reset_arm(inverse(np.array([0.7, 0.07, 0.0])).q_rad)  # the bat beside the ball
        w.reset_ball(BALL)
        yield w


# corners, the centre, odd and non-square sizes, the whole frame
BOXES = [(0, 0, 32, 32), (32, 32, 32, 32), (0, 40, 24, 24), (45, 3, 19, 40), (10, 20, 33, 17), (0, 0, 64, 64)]


@pytest.mark.parametrize("box", BOXES)
def test_a_window_is_the_crop_of_the_full_frame(scene: World, box: tuple[int, int, int, int]) -> None:
    full = render(scene, CAM)
    win = render_window(scene, CAM, None, box)
    u0, v0, w, h = box
    crop = np.s_[v0:v0 + h, u0:u0 + w]
    assert win.rgb.shape == (h, w, 3) and win.mask.shape == (h, w) and win.depth_m.shape == (h, w)
    # TinyRenderer rasterises the same triangles at the same pixel centres; rounding may
    # flip a rare edge pixel's colour (18 of 148,480 pixels at 128 px in a sweep), never a class
    assert np.mean(np.any(win.rgb != full.rgb[crop], axis=-1)) <= 0.002
    assert np.mean(win.mask != full.mask[crop]) <= 0.001
    np.testing.assert_allclose(win.depth_m, full.depth_m[crop], atol=1e-4)
    np.testing.assert_allclose(win.K[:2, 2], full.K[:2, 2] - [u0, v0])
    np.testing.assert_allclose(win.K[[0, 1], [0, 1]], full.K[[0, 1], [0, 1]])
    np.testing.assert_array_equal(win.T_cam_world, full.T_cam_world)


def test_the_windows_camera_projects_the_ball_onto_its_mask(scene: World) -> None:
    uv = CAM.camera.project(BALL)
    box = clamp_window(uv + [3.0, -2.0], (16, 16), (CAM.width, CAM.height))
    win = render_window(scene, CAM, None, box)
    v, u = np.nonzero(win.mask == CLASS_IDS["ball"])
    assert len(u) > 20
    uv_win = np.array([u.mean(), v.mean()])
    np.testing.assert_allclose(uv_win, uv - box[:2], atol=0.3)
    np.testing.assert_allclose(uv_win, project(BALL, win.K, win.T_cam_world), atol=0.3)


@pytest.mark.parametrize("box", [(-1, 0, 32, 32), (40, 0, 32, 32), (0, 50, 16, 16), (0, 0, 0, 8)])
def test_a_window_outside_the_frame_is_refused(scene: World, box: tuple[int, int, int, int]) -> None:
    with pytest.raises(ValueError, match="clamp_window"):
        render_window(scene, CAM, None, box)


def test_a_window_costs_less_than_the_frame(scene: World) -> None:
    """Loose (a loaded machine): a 16x16 window of a 128 px frame fills 1/64 of its pixels."""
    import time

    cam = dataclasses.replace(CAM, width=128, height=128)
    box = clamp_window(cam.camera.project(BALL), (16, 16), (128, 128))

    def best(fn) -> float:
        times = []
        for _ in range(7):
            t0 = time.perf_counter()
            fn()
            times.append(time.perf_counter() - t0)
        return min(times)

    assert best(lambda: render_window(scene, cam, None, box)) < best(lambda: render(scene, cam))
