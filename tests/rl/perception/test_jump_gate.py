"""Detector mode's last-estimate filter holds back ball reads that jump (issue: impossible reads)."""

from __future__ import annotations

import numpy as np

from rl.perception.core import CONFIRM_READS, JUMP_M, LastEstimateFilter
from vision.types import Detection

NAN2, NAN3 = np.full(2, np.nan), np.full(3, np.nan)
BUCKET = np.array([0.97, 0.0, -0.04])
BALL = np.array([0.8, 0.02, 0.0])


def _read(xyz: np.ndarray | None) -> Detection:
    """A detection of the ball at ``xyz`` (None: missed) and of the bucket where it stands."""
    found = xyz is not None
    return Detection(NAN2, np.asarray(xyz, float) if found else NAN3, found, NAN2, BUCKET.copy(), True)


def _filter(**kw) -> LastEstimateFilter:
    return LastEstimateFilter(np.array([0.8, 0.0, 0.0]), np.array([0.97, 0.0, -0.04]), **kw)


def test_a_read_that_jumps_is_held_back_until_consecutive_reads_confirm_it() -> None:
    f = _filter()
    assert f.update(_read(BALL)).ball_found
    far = BALL + [0.0, 0.22, 0.0]  # the obstacles level's 22 cm jump as the bat came near
    for k in range(CONFIRM_READS - 1):
        est = f.update(_read(far + [0.001 * k, 0.0, 0.0]))
        assert not est.ball_found and np.array_equal(est.ball_xyz_world, BALL), k
    est = f.update(_read(far))
    assert est.ball_found and np.array_equal(est.ball_xyz_world, far)  # confirmed: the ball is there
    assert f.held == CONFIRM_READS


def test_a_read_that_flickers_between_the_ball_and_a_misread_never_takes_the_misread() -> None:
    f = _filter()
    f.update(_read(BALL))
    far = BALL + [0.1, 0.0, 0.0]
    for _ in range(10):
        assert not f.update(_read(far)).ball_found
        est = f.update(_read(BALL + [0.001, 0.0, 0.0]))
        assert est.ball_found and abs(est.ball_xyz_world[0] - 0.801) < 1e-12
    f.update(_read(None))  # a miss neither confirms nor breaks the jump's reads
    assert np.array_equal(f.update(_read(far)).ball_xyz_world[:1], [0.801])


def test_reads_within_the_gate_are_taken_as_they_are_and_the_first_read_of_an_episode_is_taken() -> None:
    f = _filter()
    first = np.array([0.6, -0.1, 0.0])  # far from the prior: taken
    est = f.update(_read(first))
    assert est.ball_found and np.array_equal(est.ball_xyz_world, first)
    rolled = first + [0.0, 0.9 * JUMP_M, 0.0]
    assert np.array_equal(f.update(_read(rolled)).ball_xyz_world, rolled)
    f.reset()
    assert f.held == 0 and f.update(_read(BALL + [0.3, 0.0, 0.0])).ball_found


def test_no_gate_takes_every_read() -> None:
    f = _filter(jump_m=0.0)
    f.update(_read(BALL))
    far = BALL + [0.0, 0.22, 0.0]
    assert np.array_equal(f.update(_read(far)).ball_xyz_world, far) and f.held == 0
