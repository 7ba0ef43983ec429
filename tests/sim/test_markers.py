"""The aim level's calibration markers: painted on the table, seen, never the ball or the bucket."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from kinematics import project
from sim import CLASS_IDS, World, render
from sim.config import MarkerConfig
from sim.levels import AIM_SCENE, AimScene
from sim.markers import MARKER_BODIES, marker_meshes
from vision.ball_fit import ball_from_mask

CAM = dataclasses.replace(AIM_SCENE.camera, width=128, height=128)


@pytest.fixture(scope="module")
def aim() -> World:
    with World(AIM_SCENE) as w:
        yield w


def test_the_markers_are_table_in_masks_and_dark_on_light(aim: World) -> None:
    frame = render(aim, CAM)
    uv = np.round(project(AIM_SCENE.marker_xyz_world, CAM.K, CAM.T_cam_world)).astype(int)
    assert np.all((uv >= 0) & (uv < 128))  # every marker in view
    assert np.all(frame.mask[uv[:, 1], uv[:, 0]] == CLASS_IDS["table"])
    grey = frame.rgb.astype(float).mean(axis=-1)
    assert np.all(grey[uv[:, 1], uv[:, 0]] < 40)  # the disc's centre is dark
    assert np.all(grey[uv[:, 1], uv[:, 0] + 4] > 150)  # its white square beside it (1.3 disc radii out)
    # the true ball mask, through the Hough/contour stage, finds the ball, not a marker
    ball_uv = project(aim.position("ball"), CAM.K, CAM.T_cam_world)
    est = ball_from_mask(frame.mask == CLASS_IDS["ball"], radius_px=5.9)
    assert est.found and np.linalg.norm(est.uv_hough - ball_uv) < 1.0
    assert np.min(np.linalg.norm(uv - est.uv_hough, axis=1)) > 15


def test_they_stay_clear_of_the_ball_at_reset_and_of_the_bucket() -> None:
    m, level = AIM_SCENE.markers, AimScene()
    assert m is not None
    xy = np.asarray(m.centres_xy)
    half = m.square_half_m + AIM_SCENE.ball.radius
    (x0, x1), y = level.ball_x_range_m, level.ball_y_range_m
    clear_x = (xy[:, 0] + half < x0) | (xy[:, 0] - half > x1)
    assert np.all(clear_x | (np.abs(xy[:, 1]) - half > y))  # no ball start touches a square
    assert np.all(xy[:, 0] + m.square_half_m <= AIM_SCENE.table.x_max)  # on the table, short of the bucket


def test_they_are_visual_only_static_and_absent_from_the_paper_level(aim: World) -> None:
    for name in MARKER_BODIES:
        body = aim.bodies[name]
        assert aim.client.getCollisionShapeData(body, -1) == ()  # nothing collides with paint
        assert aim.client.getNumJoints(body) == 0 and aim.client.getDynamicsInfo(body, -1)[0] == 0.0
    with World() as paper:
        assert not set(MARKER_BODIES) & set(paper.bodies)
        assert paper.scene.marker_xyz_world.shape == (0, 3)


def test_the_ball_rolls_over_a_marker_as_over_the_table(aim: World) -> None:
    state = aim.save_state()
    try:
        x, y = AIM_SCENE.markers.centres_xy[0]  # type: ignore[union-attr]
        aim.reset_ball(np.array([x, y, AIM_SCENE.ball_start_xyz[2]]))
        aim.step(60)
        assert aim.position("ball")[2] == pytest.approx(AIM_SCENE.ball_start_xyz[2], abs=2e-4)
    finally:
        aim.restore_state(state)


def test_bad_marker_layouts_are_refused() -> None:
    with pytest.raises(ValueError, match="centres_xy is empty"):
        marker_meshes(MarkerConfig(), -0.025)
    with pytest.raises(ValueError, match="under the square's half side"):
        marker_meshes(MarkerConfig(centres_xy=((0.6, 0.2),), disc_radius_m=0.03), -0.025)
