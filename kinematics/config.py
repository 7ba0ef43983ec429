"""The arm's one source of truth: DH numbers, joint limits and the bat's shape.

Both :mod:`kinematics` (forward and inverse kinematics) and the URDF writer in
:mod:`sim` read :class:`ArmConfig`; nothing else states a link length.

The DH table is the paper's Table 1 (standard Denavit-Hartenberg convention,
``T_i = Rz(theta_i) Tz(d_i) Tx(a_i) Rx(alpha_i)``)::

    i   a    alpha   d    theta
    1   0    90 deg  L1   q1
    2   L2   0       0    q2
    3   L3   0       0    q3
    4   L4   0       0    q4

Scene coordinates follow the paper's section 3.1: the robot base sits at the
world origin, the ball centre starts at (0.8, 0, 0) and the bat tip at
(0.42, -0.08, 0.22), metres.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

__all__ = ["ArmConfig", "BatConfig", "DEFAULT_ARM"]


@dataclass(frozen=True)
class BatConfig:
    """The bat-shaped last link: a thin handle, a thicker barrel and a rounded tip.

    The tip is a hemisphere whose centre is the DH frame 4 origin, so the point
    that kinematics calls "the tip" is the centre of the bat's rounded end and a
    strike with phi = 0 at the ball centre's height is a point contact at the
    ball's equator (the paper's section 3.1).
    """

    handle_radius: float = 0.008
    """Radius of the handle next to joint 4, metres."""
    barrel_radius: float = 0.014
    """Radius of the barrel and of the hemispherical tip, metres."""
    barrel_length: float = 0.10
    """Length of the barrel, measured back from the tip centre, metres."""
    mass: float = 0.15
    """Mass of the whole bat link, kg."""


@dataclass(frozen=True)
class ArmConfig:
    """Link lengths, joint limits and link shapes of the 4-DOF arm.

    The defaults are chosen so that, with the last link horizontal (phi = 0),
    the bat tip reaches every point of the strike region (x in [0.55, 0.85] m,
    |y| <= 0.15 m, z = 0) with the elbow up and joint limits respected, and the
    paper's start tip position (0.42, -0.08, 0.22) is reachable too.
    """

    L1: float = 0.20
    """Shoulder height above the base, d1 in Table 1, metres."""
    L2: float = 0.40
    """Upper arm length, a2, metres."""
    L3: float = 0.35
    """Forearm length, a3, metres."""
    L4: float = 0.20
    """Bat length from joint 4 to the tip centre, a4, metres."""
    q_min_rad: tuple[float, float, float, float] = (
        -math.radians(150.0),
        -math.radians(30.0),
        -math.radians(170.0),
        -math.radians(150.0),
    )
    """Lower joint limits (q1..q4), radians."""
    q_max_rad: tuple[float, float, float, float] = (
        math.radians(150.0),
        math.radians(150.0),
        math.radians(10.0),
        math.radians(150.0),
    )
    """Upper joint limits (q1..q4), radians."""
    link_radius: float = 0.018
    """Radius of the column, upper arm and forearm cylinders, metres."""
    link_masses: tuple[float, float, float] = (1.0, 0.8, 0.5)
    """Masses of link 1 (column), link 2 and link 3, kg."""
    max_force: tuple[float, float, float, float] = (80.0, 80.0, 60.0, 40.0)
    """Joint motor force (torque) limits for position control, N m."""
    max_velocity: tuple[float, float, float, float] = (6.0, 6.0, 8.0, 10.0)
    """Joint velocity limits for position control, rad/s."""
    bat: BatConfig = field(default_factory=BatConfig)
    """The bat-shaped last link."""

    @property
    def dh(self) -> np.ndarray:
        """DH table as a (4, 3) array of (a, alpha, d) per joint; metres and radians."""
        return np.array(
            [
                [0.0, math.pi / 2.0, self.L1],
                [self.L2, 0.0, 0.0],
                [self.L3, 0.0, 0.0],
                [self.L4, 0.0, 0.0],
            ]
        )

    @property
    def q_min(self) -> np.ndarray:
        """Lower joint limits as a (4,) float array, radians."""
        return np.asarray(self.q_min_rad, dtype=float)

    @property
    def q_max(self) -> np.ndarray:
        """Upper joint limits as a (4,) float array, radians."""
        return np.asarray(self.q_max_rad, dtype=float)


DEFAULT_ARM = ArmConfig()
"""The arm used everywhere unless a config says otherwise."""
