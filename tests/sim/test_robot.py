"""The robot role: Δxyz action -> IK -> joint targets, one control step, the tip from FK."""

from __future__ import annotations

import numpy as np

from sim import SceneConfig, World
from sim.robot import Robot, RobotConfig


def test_an_action_moves_the_commanded_tip_by_at_most_n_per_axis_within_the_workspace() -> None:
    with World() as world:
        robot = Robot(world)
        robot.reset()
        start = robot.target_xyz.copy()
        step = robot.set_action(np.array([5.0, -5.0, 0.5]))  # clipped to [-1, 1]
        n = robot.config.action_scale_m
        np.testing.assert_allclose(robot.target_xyz - start, [n, -n, 0.5 * n], atol=1e-12)
        assert abs(step.step_m - np.linalg.norm([n, -n, 0.5 * n])) < 1e-12 and not step.ik_clamped
        for _ in range(40):
            robot.set_action(np.array([1.0, 1.0, 1.0]))
        np.testing.assert_allclose(robot.target_xyz, RobotConfig().workspace_max_xyz)


def test_the_tip_is_fk_of_the_measured_joints_and_agrees_with_pybullet() -> None:
    with World() as world:
        robot = Robot(world)
        robot.reset()
        np.testing.assert_allclose(robot.tip_xyz(), SceneConfig().start_tip_xyz, atol=1e-4)
        for _ in range(10):
            robot.set_action(np.array([1.0, 0.5, -1.0]))
            assert not robot.run_control_step(stop_on_contact_with=None)
        assert np.linalg.norm(robot.tip_xyz() - world.tip_xyz()) < 1e-5
        assert np.linalg.norm(robot.tip_xyz() - np.asarray(SceneConfig().start_tip_xyz)) > 0.05


def test_a_control_step_is_the_physics_own_substeps_and_stops_at_contact() -> None:
    scene = SceneConfig()
    assert scene.physics.control_dt_s == scene.physics.substeps * scene.physics.time_step
    with World(scene) as world:
        robot = Robot(world)
        robot.reset()
        assert robot.control_dt_s == scene.physics.control_dt_s
        world.reset_ball(np.array([0.44, -0.08, 0.0]))  # right under the bat's path
        touched = False
        for _ in range(30):
            robot.set_action(np.array([0.0, 0.0, -1.0]))
            if robot.run_control_step():
                touched = True
                break
        assert touched and world.in_contact("arm", "ball")
