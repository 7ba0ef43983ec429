"""Forward and inverse kinematics: closed forms, round trips, limits, never NaN."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import assume, given
from hypothesis import strategies as st

from kinematics import DEFAULT_ARM, forward, in_limits, inverse

ARM = DEFAULT_ARM
finite = st.floats(allow_nan=False, allow_infinity=False, width=64)


def _closed_form_tip(q: np.ndarray) -> np.ndarray:
    """Eq. 7 with Table 1's L1 in d1 (not in the radial sum)."""
    q1, q2, q3, q4 = np.moveaxis(q, -1, 0)
    r = ARM.L2 * np.cos(q2) + ARM.L3 * np.cos(q2 + q3) + ARM.L4 * np.cos(q2 + q3 + q4)
    z = ARM.L1 + ARM.L2 * np.sin(q2) + ARM.L3 * np.sin(q2 + q3) + ARM.L4 * np.sin(q2 + q3 + q4)
    return np.stack([np.cos(q1) * r, np.sin(q1) * r, z], axis=-1)


def _random_q(rng: np.random.Generator, n: int) -> np.ndarray:
    return rng.uniform(ARM.q_min, ARM.q_max, size=(n, 4))


def test_forward_matches_corrected_eq7_for_a_batch() -> None:
    q = _random_q(np.random.default_rng(0), 500).reshape(5, 100, 4)
    fk = forward(q)
    assert fk.frames.shape == (5, 100, 5, 4, 4)
    assert fk.tip_xyz.shape == (5, 100, 3)
    np.testing.assert_allclose(fk.tip_xyz, _closed_form_tip(q), atol=1e-12)


def test_forward_frames_are_rigid_and_start_at_the_base() -> None:
    fk = forward(_random_q(np.random.default_rng(1), 50))
    R = fk.frames[..., :3, :3]
    np.testing.assert_allclose(R @ np.swapaxes(R, -1, -2), np.broadcast_to(np.eye(3), R.shape), atol=1e-12)
    np.testing.assert_allclose(np.linalg.det(R), 1.0, atol=1e-12)
    np.testing.assert_allclose(fk.frames[:, 0], np.broadcast_to(np.eye(4), (50, 4, 4)))
    # Frame 1 is the shoulder, at height L1 on the z axis whatever q is.
    np.testing.assert_allclose(fk.frames[:, 1, :3, 3], np.tile([0.0, 0.0, ARM.L1], (50, 1)), atol=1e-12)


def test_forward_rejects_wrong_shape() -> None:
    with pytest.raises(ValueError, match=r"\(\.\.\., 4\)"):
        forward(np.zeros(3))


def test_phi_is_the_pitch_of_the_last_link() -> None:
    q = np.array([0.3, 0.9, -1.4, 0.5])
    x4 = forward(q).frames[4, :3, 0]
    pitch = np.arctan2(x4[2], np.hypot(x4[0], x4[1]))
    assert pitch == pytest.approx(q[1] + q[2] + q[3])


@given(
    q1=st.floats(-2.5, 2.5),
    q2=st.floats(ARM.q_min[1], ARM.q_max[1]),
    q3=st.floats(max(ARM.q_min[2], -np.pi) + 1e-3, -1e-3),
    q4=st.floats(ARM.q_min[3], ARM.q_max[3]),
)
def test_ik_fk_round_trip_over_the_reachable_workspace(q1, q2, q3, q4) -> None:
    q = np.array([q1, q2, q3, q4])
    fk = forward(q)
    # Targets on the side of the z axis that q1 faces (else atan2 picks q1 + pi).
    assume(np.dot(fk.tip_xyz[:2], [np.cos(q1), np.sin(q1)]) > 0.02)
    phi = q2 + q3 + q4
    ik = inverse(fk.tip_xyz, phi=phi)
    assert bool(ik.reachable)
    assert np.linalg.norm(forward(ik.q_rad).tip_xyz - fk.tip_xyz) <= 1e-6
    # The elbow-up solution is unique, so IK gives back the very joints.
    np.testing.assert_allclose(ik.q_rad, q, atol=1e-6)


@given(x=finite, y=finite, z=finite, phi=finite)
def test_ik_never_gives_nan_and_respects_limits(x, y, z, phi) -> None:
    ik = inverse(np.array([x, y, z]), phi=phi)
    assert np.all(np.isfinite(ik.q_rad))
    assert bool(in_limits(ik.q_rad))
    assert ik.reachable.dtype == bool


def test_strike_region_and_start_pose_are_reachable_with_phi_zero() -> None:
    xs, ys = np.meshgrid(np.linspace(0.55, 0.85, 61), np.linspace(-0.15, 0.15, 61))
    targets = np.stack([xs, ys, np.zeros_like(xs)], axis=-1)
    ik = inverse(targets, phi=0.0)
    assert ik.reachable.all()
    np.testing.assert_allclose(forward(ik.q_rad).tip_xyz, targets, atol=1e-9)
    start = np.array([0.42, -0.08, 0.22])
    ik0 = inverse(start)
    assert bool(ik0.reachable)
    np.testing.assert_allclose(forward(ik0.q_rad).tip_xyz, start, atol=1e-9)


def test_elbow_is_up_and_solution_is_continuous_between_neighbours() -> None:
    path = np.linspace([0.42, -0.08, 0.22], [0.85, 0.15, 0.0], 2000)
    ik = inverse(path)
    assert ik.reachable.all()
    assert np.all(ik.q_rad[:, 2] <= 0.0)  # elbow up
    elbow_z = forward(ik.q_rad).frames[:, 2, 2, 3]
    wrist_z = forward(ik.q_rad).frames[:, 3, 2, 3]
    assert np.all(elbow_z > wrist_z)
    step = np.abs(np.diff(ik.q_rad, axis=0)).max()
    assert step < 0.01  # 2000 points over ~0.5 m: no branch jump


def test_unreachable_target_is_clamped_and_flagged() -> None:
    far = np.array([[2.0, 0.0, 0.0], [0.0, 0.0, 0.0], [0.05, 0.0, 0.2]])
    ik = inverse(far)
    assert not ik.reachable.any()
    tip = forward(ik.q_rad).tip_xyz
    # Too far along +x: the arm stretches along +x as far as it can.
    assert tip[0, 0] > 0.9 and abs(tip[0, 1]) < 1e-9
    assert np.linalg.norm(tip[0] - far[0]) < 2.0 - 0.9


def test_ik_satisfies_the_papers_a_sin_b_cos_c_relation() -> None:
    """Eq. 8's a sin(q2) + b cos(q2) = c, with S1, S2 as derived in kinematics.arm."""
    target = np.array([0.7, 0.05, 0.0])
    q1, q2, _, _ = inverse(target).q_rad
    s1 = np.hypot(target[0], target[1]) - ARM.L4
    s2 = target[2] - ARM.L1
    a, b, c = 2 * s2 * ARM.L2, 2 * s1 * ARM.L2, s1**2 + s2**2 + ARM.L2**2 - ARM.L3**2
    assert a * np.sin(q2) + b * np.cos(q2) == pytest.approx(c)
    assert q1 == pytest.approx(np.arctan2(target[1], target[0]))


def test_the_closed_form_tip_agrees_with_the_dh_chain_one_vector_or_a_batch() -> None:
    from kinematics import tip_position

    q = np.random.default_rng(3).uniform(-3.0, 3.0, (500, 4))
    np.testing.assert_allclose(tip_position(q), forward(q).tip_xyz, atol=1e-12)
    for qi in q[:50]:  # the scalar fast path
        np.testing.assert_allclose(tip_position(qi), forward(qi).tip_xyz, atol=1e-12)
    assert tip_position(q[0]).shape == (3,) and tip_position(q.reshape(50, 10, 4)).shape == (50, 10, 3)
