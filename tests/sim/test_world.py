"""The PyBullet world: FK agreement, scene layout, determinism, save/restore, physics."""

from __future__ import annotations

import numpy as np
import pybullet as pb
import pytest

from kinematics import DEFAULT_ARM, forward, inverse
from sim import SceneConfig, World
from sim.urdf import JOINT_INDICES


def test_numpy_fk_matches_pybullet_for_random_joints(world: World) -> None:
    rng = np.random.default_rng(0)
    for q in rng.uniform(DEFAULT_ARM.q_min, DEFAULT_ARM.q_max, size=(50, 4)):
        world.reset_arm(q)
        fk = forward(q)
        pos, quat = world.tip_pose()
        assert np.linalg.norm(pos - fk.tip_xyz) <= 1e-5
        R = np.array(pb.getMatrixFromQuaternion(quat)).reshape(3, 3)
        np.testing.assert_allclose(R, fk.frames[4, :3, :3], atol=1e-5)
        # URDF link i's frame is DH frame i-1 turned by q_i: same origin.
        for i in JOINT_INDICES:
            link = world.client.getLinkState(world.bodies["arm"], i, computeForwardKinematics=True)
            assert np.linalg.norm(np.array(link[4]) - fk.frames[i, :3, 3]) <= 1e-5


def test_urdf_joint_limits_come_from_the_arm_config(world: World) -> None:
    for i in JOINT_INDICES:
        info = world.client.getJointInfo(world.bodies["arm"], i)
        assert info[8] == pytest.approx(DEFAULT_ARM.q_min[i])
        assert info[9] == pytest.approx(DEFAULT_ARM.q_max[i])
        assert info[10] == pytest.approx(DEFAULT_ARM.max_force[i])
        assert info[11] == pytest.approx(DEFAULT_ARM.max_velocity[i])


def test_scene_follows_the_papers_coordinates() -> None:
    scene = SceneConfig()
    with World(scene) as w:
        np.testing.assert_allclose(w.position("ball"), [0.8, 0.0, 0.0], atol=1e-9)
        np.testing.assert_allclose(w.position("bucket"), [0.97, 0.0, -0.1], atol=1e-9)
        np.testing.assert_allclose(w.tip_xyz(), [0.42, -0.08, 0.22], atol=1e-5)
        np.testing.assert_allclose(w.position("arm"), [0.0, 0.0, 0.0], atol=1e-9)
    assert scene.ball_start_xyz[2] - scene.ball.radius == pytest.approx(scene.table.top_z)
    assert 0.8 + scene.ball.radius < scene.table.x_max < 0.97 - scene.bucket.outer_half_extent
    assert scene.bucket.rim_z < scene.table.top_z


def _roll(w: World, v: float, seconds: float = 3.0) -> np.ndarray:
    w.client.resetBaseVelocity(w.bodies["ball"], [v, 0.0, 0.0], [0.0, v / w.scene.ball.radius, 0.0])
    w.step(int(seconds / w.scene.physics.time_step))
    return w.position("ball")


def _in_bucket(scene: SceneConfig, xyz: np.ndarray) -> bool:
    k = scene.bucket
    cx, cy, _ = k.centre_xyz
    inside_xy = max(abs(xyz[0] - cx), abs(xyz[1] - cy)) < k.inner_half_extent
    return bool(inside_xy and xyz[2] < k.rim_z)


def test_a_ball_rolled_at_moderate_speed_lands_in_the_bucket_and_a_fast_one_flies_past() -> None:
    with World() as w:
        start = w.save_state()
        assert _in_bucket(w.scene, _roll(w, 0.6))
        w.restore_state(start)
        assert not _in_bucket(w.scene, _roll(w, 3.0))
        w.restore_state(start)
        still = _roll(w, 0.0, seconds=1.0)
        np.testing.assert_allclose(still, [0.8, 0.0, 0.0], atol=1e-4)  # rests on the table


def _strike_trace(seed: int) -> np.ndarray:
    """Drive the arm along a random seeded tip path through the ball; return every state."""
    rng = np.random.default_rng(seed)
    trace = []
    with World() as w:
        tip = w.tip_xyz()
        for _ in range(60):
            tip = tip + rng.uniform(-0.02, 0.02, 3) + np.array([0.01, 0.0, -0.004])
            w.control_joints(inverse(tip).q_rad)
            w.step()
            trace.append(np.concatenate([w.joint_angles(), w.position("ball"), w.velocity("ball")]))
    return np.array(trace)


def test_world_is_deterministic_for_the_same_seed_and_actions() -> None:
    a, b = _strike_trace(3), _strike_trace(3)
    assert np.array_equal(a, b)
    assert not np.array_equal(a, _strike_trace(4))


def test_save_and_restore_state_replays_exactly() -> None:
    with World() as w:
        w.control_joints(inverse(np.array([0.7, 0.0, 0.05])).q_rad)
        w.step(20)
        sid = w.save_state()
        w.step(50)
        after = (w.joint_angles(), w.position("ball"))
        w.restore_state(sid)
        w.step(50)
        np.testing.assert_array_equal(w.joint_angles(), after[0])
        np.testing.assert_array_equal(w.position("ball"), after[1])


def test_a_snapshot_taken_before_any_step_restores_a_world_without_contacts() -> None:
    with World() as w:
        start = w.save_state()
        w.step(5)
        assert w.client.getContactPoints()  # the ball on the table
        w.restore_state(start)  # PyBullet alone kept that point, with its impulse, for the next step
        assert w.client.getContactPoints() == ()
        w.step(5)
        assert w.in_contact("ball", "table")


def test_position_control_reaches_a_target_and_respects_velocity_limits() -> None:
    with World() as w:
        target = inverse(np.array([0.6, 0.05, 0.05])).q_rad
        w.control_joints(target)
        peak = 0.0
        for _ in range(240):
            w.step(1)
            peak = max(peak, float(np.max(np.abs(w.joint_velocities()) / DEFAULT_ARM.max_velocity[:4])))
        np.testing.assert_allclose(w.joint_angles(), target, atol=2e-3)
        assert peak <= 1.05


def test_bat_contacts_the_ball_when_driven_through_it() -> None:
    with World() as w:
        assert not w.in_contact("arm", "ball")
        w.reset_arm(inverse(np.array([0.65, 0.0, 0.0])).q_rad)
        touched = False
        for x in np.linspace(0.65, 0.8, 40):
            w.control_joints(inverse(np.array([x, 0.0, 0.0])).q_rad)
            w.step()
            touched |= w.in_contact("arm", "ball")
        assert touched
        assert w.position("ball")[0] > 0.8 + 1e-3
