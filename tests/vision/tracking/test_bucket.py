"""The bucket's walls in the tracker's motion model: contacts, bounces, sub-stepped flight."""

from __future__ import annotations

import numpy as np
import pytest

from vision.tracking.bucket import BucketWalls, bounce, fly

WALLS = BucketWalls(centre_xy=(1.05, 0.0), inner_half_m=0.05, wall_m=0.006, rim_z=-0.08, bottom_z=-0.18)
R = 0.025
G = np.array([0.0, 0.0, -9.81])


@pytest.mark.parametrize("xyz, depth, normal", [
    ((1.103, 0.0, -0.057), 0.002, (0.0, 0.0, 1.0)),  # over the far wall's top
    ((1.09, 0.0, -0.07), R - np.hypot(0.01, 0.01), (-np.sqrt(0.5), 0.0, np.sqrt(0.5))),  # its inner edge
    ((1.05 - 0.056 - 0.02, 0.0, -0.11), 0.005, (-1.0, 0.0, 0.0)),  # the near wall's outer face
    ((1.05, 0.03, -0.12), 0.005, (0.0, -1.0, 0.0)),  # the +y wall's inner face, below the rim
])
def test_a_ball_touching_a_wall_gives_its_depth_and_normal(xyz: tuple, depth: float, normal: tuple) -> None:
    hit = WALLS.contact(np.array(xyz), R)
    assert hit is not None
    assert hit[0] == pytest.approx(depth, abs=1e-9)
    np.testing.assert_allclose(hit[1], normal, atol=1e-9)


@pytest.mark.parametrize("xyz", [(1.05, 0.0, -0.12), (1.05, 0.0, -0.04), (0.95, 0.0, -0.1), (1.103, 0.0, -0.05)])
def test_a_ball_clear_of_the_walls_touches_nothing(xyz: tuple) -> None:
    assert WALLS.contact(np.array(xyz), R) is None


def test_a_bounce_reverses_the_normal_speed_times_the_restitution_and_friction_slows_the_rest() -> None:
    v = bounce(np.array([1.0, 0.0, -1.0]), np.array([0.0, 0.0, 1.0]), restitution=0.1, friction=0.2)
    np.testing.assert_allclose(v, [1.0 - 0.2 * 1.1, 0.0, 0.1])
    v = bounce(np.array([1.0, 0.0, -1.0]), np.array([0.0, 0.0, 1.0]), restitution=0.1, friction=1.0)
    assert v[0] == pytest.approx(5 / 7)  # no slower than rolling
    leaving = np.array([1.0, 0.0, 0.5])
    np.testing.assert_array_equal(bounce(leaving, np.array([0.0, 0.0, 1.0]), 0.1, 1.0), leaving)


def test_a_ball_dropped_on_the_rim_stays_on_it_and_one_in_the_open_falls() -> None:
    p, v = np.array([1.103, 0.0, -0.05]), np.zeros(3)
    for _ in range(30):
        p, v, _ = fly(p, v, G, 1 / 60, R, WALLS, 0.089, 0.48)
    assert p[2] == pytest.approx(-0.08 + R, abs=0.001)
    p, v, touched = fly(np.array([1.05, 0.0, -0.1]), np.zeros(3), G, 1 / 60, R, WALLS, 0.089, 0.48)
    assert not touched and p[2] == pytest.approx(-0.1 - 0.5 * 9.81 / 3600)


def test_a_ball_that_reaches_the_rim_within_a_frame_bounces_off_its_top() -> None:
    """Falling at 1 m/s onto the rim's top while moving in: the contact is found where it
    happens (on the top: vz reversed), not at the frame's end past the edge (sideways)."""
    p0, v0 = np.array([0.99, 0.0, -0.047]), np.array([1.0, 0.0, -1.0])  # over the near wall's top
    p, v, touched = fly(p0, v0, G, 1 / 60, R, WALLS, 0.089, 0.48)
    assert touched
    assert v[2] > -0.1 and v[0] > 0.6  # bounced up off the top, still moving in
    assert p[2] >= -0.08 + R - 0.002
