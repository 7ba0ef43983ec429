"""WindowRenderer: the static scene drawn once, the moving bodies each time, the pixels TinyRenderer's."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from kinematics import clamp_window, inverse
from sim import CLASS_IDS, WindowRenderer, World, render, render_window
from sim.bench_light import LightClientRenderer
from sim.bench_render import _Stage
from sim.levels import AIM_SCENE, LEVELS
from sim.looks import LookRandomizer
from sim.randomization import preset

CAM = dataclasses.replace(AIM_SCENE.camera, width=64, height=64)


@pytest.fixture(scope="module")
def dressed() -> tuple[World, object]:
    """The aim level's world in a full-preset look (textures, distractors), shadows off."""
    with World(AIM_SCENE) as w:
        looks = LookRandomizer(w, preset("full"), solid_distractors=True)
        cam, light = looks.draw(np.random.default_rng(3), CAM, np.array([0.75, 0.0, 0.0]))
        yield w, (cam, dataclasses.replace(light, shadow=False))


def _pose(world: World, ball: np.ndarray, tip: np.ndarray) -> None:
    world.reset_ball(ball)
    world.reset_arm(inverse(tip).q_rad)


# the ball on the table and in the air, the bat beside it and over it
STATES = [((0.75, 0.0, 0.0), (0.70, 0.02, 0.0)), ((0.68, 0.08, 0.06), (0.62, 0.05, 0.02)),
          ((0.80, -0.1, 0.0), (0.79, -0.08, 0.05))]


@pytest.mark.parametrize("ball, tip", STATES)
def test_frames_and_windows_are_tinyrenderers_as_ball_and_arm_move(dressed, ball, tip) -> None:
    world, (cam, light) = dressed
    renderer = WindowRenderer(world, tile_px=16)
    for px in (64, 128):  # the acquisition frame and a sensor of twice its resolution
        c = dataclasses.replace(cam, width=px, height=px)
        for step in range(3):  # the background is drawn once; the ball and the arm move under it
            b, t = np.array(ball) + [0.01 * step, 0.0, 0.0], np.array(tip) + [0.01 * step, 0.0, 0.0]
            _pose(world, b, t)
            full = render(world, c, light)
            got = renderer.render(c, light)
            np.testing.assert_array_equal(got.rgb, full.rgb)
            np.testing.assert_array_equal(got.mask, full.mask)
            np.testing.assert_array_equal(got.depth_m, full.depth_m)
            assert np.any(full.mask == CLASS_IDS["arm"]) and np.any(full.mask == CLASS_IDS["ball"])
            for side in (px // 4, px // 2):
                box = clamp_window(c.camera.project(b), (side, side), (px, px))
                win, tiny = renderer.render(c, light, box), render_window(world, c, light, box)
                u0, v0, w, h = box
                crop = np.s_[v0:v0 + h, u0:u0 + w]
                # as render_window: the full frame's pixels but for TinyRenderer's rare rounding at an edge
                assert np.mean(np.any(win.rgb != full.rgb[crop], axis=-1)) <= 0.002
                assert np.mean(win.mask != full.mask[crop]) <= 0.001
                np.testing.assert_allclose(win.depth_m, full.depth_m[crop], atol=1e-4)
                assert np.mean(np.any(win.rgb != tiny.rgb, axis=-1)) <= 0.002
                np.testing.assert_array_equal(win.K, tiny.K)


def test_a_static_body_added_or_moved_is_drawn_and_the_world_is_left_as_it_was(dressed) -> None:
    world, (cam, light) = dressed
    renderer = WindowRenderer(world)
    _pose(world, np.array([0.75, 0.0, 0.0]), np.array([0.70, 0.02, 0.0]))
    before = render(world, cam, light)
    np.testing.assert_array_equal(renderer.render(cam, light).rgb, before.rgb)
    np.testing.assert_array_equal(render(world, cam, light).rgb, before.rgb)  # colours given back
    world.add_box("calibration_plate", (0.03, 0.03, 0.002), (0.62, -0.15, 0.002), (0.1, 0.1, 0.9, 1.0),
                  collide=False)
    added = render(world, cam, light)
    assert np.any(added.rgb != before.rgb)
    np.testing.assert_array_equal(renderer.render(cam, light).rgb, added.rgb)
    world.set_base_pose("calibration_plate", (0.62, 0.15, 0.002))
    np.testing.assert_array_equal(renderer.render(cam, light).rgb, render(world, cam, light).rgb)


def test_rendering_leaves_the_physics_bit_for_bit() -> None:
    def roll(renderer_every: int) -> np.ndarray:
        with World(AIM_SCENE) as w:
            renderer = WindowRenderer(w)
            w.reset_arm(inverse(np.array([0.65, 0.0, 0.05])).q_rad)
            w.reset_ball(np.array([0.70, 0.0, 0.0]))
            w.set_velocity("ball", np.array([0.9, 0.2, 0.0]))
            out = []
            for t in range(40):
                w.control_joints(inverse(np.array([0.65 + 0.003 * t, 0.01 * t, 0.05])).q_rad)
                w.step()
                if renderer_every and t % renderer_every == 0:
                    renderer.render(CAM, None, (16, 16, 24, 24))
                    renderer.render(CAM)
                out.append(np.concatenate([w.position("ball"), w.velocity("ball"), w.joint_angles()]))
            return np.array(out)

    np.testing.assert_array_equal(roll(3), roll(0))


def test_with_shadows_it_is_tinyrenderer(dressed) -> None:
    world, (cam, light) = dressed
    shadowed = dataclasses.replace(light, shadow=True)
    box = (8, 8, 24, 24)
    np.testing.assert_array_equal(WindowRenderer(world).render(cam, shadowed, box).rgb,
                                  render_window(world, cam, shadowed, box).rgb)


def test_bad_settings_and_boxes_are_refused(dressed) -> None:
    world, (cam, light) = dressed
    with pytest.raises(ValueError, match="tile_px"):
        WindowRenderer(world, tile_px=4)
    with pytest.raises(ValueError, match="clamp_window"):
        WindowRenderer(world).render(cam, light, (50, 0, 32, 32))


def test_a_window_away_from_the_arm_leaves_the_arm_out_and_keeps_the_pixels(dressed) -> None:
    world, (cam, light) = dressed
    c = dataclasses.replace(cam, width=128, height=128)
    _pose(world, np.array([0.85, -0.12, 0.0]), np.array([0.55, 0.12, 0.05]))  # the bat far from the ball
    renderer = WindowRenderer(world, tile_px=16)
    box = clamp_window(c.camera.project(np.array([0.85, -0.12, 0.0])), (16, 16), (128, 128))
    links, _, seen = renderer._moving_in_view(renderer._bodies()[0], c, box)
    assert 1 <= sum(seen) < len(links) - 3  # the ball in, most of the arm out
    win, tiny = renderer.render(c, light, box), render_window(world, c, light, box)
    np.testing.assert_array_equal(win.rgb, tiny.rgb)
    np.testing.assert_array_equal(win.mask, tiny.mask)


def test_the_light_client_draws_the_moving_bodies_as_the_world_does() -> None:
    stage = _Stage(LEVELS["aim"], "full")
    renderer = LightClientRenderer(stage.world, stage.texture_of)
    try:
        c, light, ball = stage.scene(3, dataclasses.replace(CAM, width=128, height=128))
        for step in range(3):
            b = ball + [0.01 * step, 0.0, 0.0]
            stage.pose(b, b + [-0.05, 0.02, 0.0])
            for side in (32, 64):
                box = clamp_window(c.camera.project(b), (side, side), (128, 128))
                win, tiny = renderer.render(c, light, box), render_window(stage.world, c, light, box)
                np.testing.assert_array_equal(win.rgb, tiny.rgb)  # textures and colours as the looks set them
                np.testing.assert_array_equal(win.mask, tiny.mask)
                np.testing.assert_allclose(win.depth_m, tiny.depth_m, atol=1e-5)
    finally:
        renderer.close()
        stage.world.close()
