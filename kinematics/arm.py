r"""Forward and closed-form inverse kinematics of the paper's 4-DOF arm.

Derivation (from Table 1, correcting the typos of the paper's eq. 7-8)
---------------------------------------------------------------------
With standard DH links ``T_i = Rz(q_i) Tz(d_i) Tx(a_i) Rx(alpha_i)`` and the
table ``(a, alpha, d) = (0, 90deg, L1), (L2, 0, 0), (L3, 0, 0), (L4, 0, 0)``,
joint 1 turns the arm about the world z axis and lifts frame 1 to the shoulder
at height ``L1``; the 90 deg twist makes joints 2-4 parallel, so the last
three links move in the vertical plane through the z axis at azimuth ``q1``.
Writing ``c23 = cos(q2 + q3)``, ``c234 = cos(q2 + q3 + q4)`` and so on, the
product ``T1 T2 T3 T4`` (eq. 6) has translation::

    r  = L2 c2 + L3 c23 + L4 c234          (radial distance from the z axis)
    Px = c1 r,   Py = s1 r
    Pz = L1 + L2 s2 + L3 s23 + L4 s234

The paper's eq. 7 adds ``L1`` to the radial sum and ``d1`` to ``Pz``; Table 1
puts ``L1`` in ``d1`` only, which is what is used here (and what PyBullet,
given the URDF built from the same table, reports: see the tests).

Inverse, for a tip position ``P`` and the last link's pitch
``phi = q2 + q3 + q4`` (``phi = 0``: the bat is horizontal):

1. ``q1 = atan2(Py, Px)``, so ``r = Px c1 + Py s1 = hypot(Px, Py)``.
2. The wrist (frame 3 origin) is the tip minus the last link:
   ``S1 = r - L4 cos(phi)`` (radial), ``S2 = Pz - L1 - L4 sin(phi)`` (height
   above the shoulder). These are the paper's S1 and S2 with ``L1`` moved out
   of the radial term.
3. The two-link problem ``S1 = L2 c2 + L3 c23``, ``S2 = L2 s2 + L3 s23``.
   Eliminating ``q3`` gives the paper's ``a sin(q2) + b cos(q2) = c`` with
   ``a = 2 S2 L2``, ``b = 2 S1 L2``, ``c = S1^2 + S2^2 + L2^2 - L3^2``;
   eliminating ``q2`` instead gives directly
   ``cos(q3) = (S1^2 + S2^2 - L2^2 - L3^2) / (2 L2 L3)``.
   We take ``q3 = -acos(...)`` (elbow up: the forearm bends down from the
   upper arm, so the elbow stays above the wrist and away from the table), and
   ``q2 = atan2(S2, S1) - atan2(L3 sin(q3), L2 + L3 cos(q3))``.
   One elbow branch everywhere makes the solution continuous between
   neighbouring targets; it only changes character at full stretch (q3 = 0).
4. ``q4 = phi - q2 - q3`` (wrapped to (-pi, pi]).

Unreachable targets never raise and never give NaN in the hot path: the
wrist distance is clamped onto the annulus that the q3 limits allow (the
wrist moves along the ray from the shoulder), the angles are then clipped to
the joint limits, and ``reachable`` is False. The result is the solution for
the nearest point on that ray, a cheap projection rather than the exact
nearest reachable point in Cartesian space.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from kinematics.config import DEFAULT_ARM, ArmConfig
from kinematics.transforms import dh_transform

__all__ = ["FKResult", "IKResult", "forward", "inverse", "in_limits", "tip_position"]

_INPUT_BOUND_M = 1.0e6
"""Inputs are clipped to this magnitude first, so no square can overflow."""
_REACH_TOL = 1.0e-12


class FKResult(NamedTuple):
    """Forward kinematics of a batch of joint vectors.

    Attributes:
        frames: ``(..., 5, 4, 4)`` poses of DH frames 0..4 in the world frame;
            frame 0 is the base, frame 4 sits at the bat tip's centre.
        tip_xyz: ``(..., 3)`` bat tip (frame 4 origin) position, metres, world.
    """

    frames: np.ndarray
    tip_xyz: np.ndarray


class IKResult(NamedTuple):
    """Inverse kinematics of a batch of tip targets.

    Attributes:
        q_rad: ``(..., 4)`` joint angles within the joint limits, radians.
        reachable: ``(...,)`` bool, False where the target (with the given phi)
            could not be met exactly and ``q_rad`` is the clamped solution.
    """

    q_rad: np.ndarray
    reachable: np.ndarray


def forward(q_rad: np.ndarray, arm: ArmConfig = DEFAULT_ARM) -> FKResult:
    """Forward kinematics (paper eq. 5-6) for one joint vector or a batch.

    Args:
        q_rad: ``(..., 4)`` joint angles q1..q4, radians.
        arm: link lengths (the DH table).

    Returns:
        :class:`FKResult` with every DH frame and the tip position.
    """
    q = np.asarray(q_rad, dtype=float)
    if q.shape[-1:] != (4,):
        raise ValueError(f"q_rad must have shape (..., 4), got {q.shape}")
    dh = arm.dh
    frames = np.empty(q.shape[:-1] + (5, 4, 4))
    frames[..., 0, :, :] = np.eye(4)
    T = frames[..., 0, :, :]
    for i in range(4):
        a, alpha, d = dh[i]
        T = T @ dh_transform(q[..., i], a, alpha, d)
        frames[..., i + 1, :, :] = T
    return FKResult(frames=frames, tip_xyz=frames[..., 4, :3, 3].copy())


def tip_position(q_rad: np.ndarray, arm: ArmConfig = DEFAULT_ARM) -> np.ndarray:
    """The bat tip's position alone, in closed form: ``forward(q).tip_xyz`` at a tenth of the cost.

    With Table 1 (alpha_1 = 90 deg, the other twists 0) the last three links move in the
    vertical plane at azimuth q1: ``r = L2 c2 + L3 c23 + L4 c234``, ``h = L2 s2 + L3 s23 + L4 s234``,
    and the tip is ``(r cos q1, r sin q1, L1 + h)``.

    Args:
        q_rad: ``(..., 4)`` joint angles q1..q4, radians.
        arm: link lengths.

    Returns:
        ``(..., 3)`` tip position, metres, base frame (agrees with :func:`forward` to 1e-12 m).
    """
    q = np.asarray(q_rad, dtype=float)
    if q.shape == (4,):  # one joint vector (the env's every step): plain floats are faster
        q1, q2, q3, q4 = (float(v) for v in q)
        a23, a234 = q2 + q3, q2 + q3 + q4
        r = arm.L2 * math.cos(q2) + arm.L3 * math.cos(a23) + arm.L4 * math.cos(a234)
        h = arm.L2 * math.sin(q2) + arm.L3 * math.sin(a23) + arm.L4 * math.sin(a234)
        return np.array([r * math.cos(q1), r * math.sin(q1), arm.L1 + h])
    q2, q23 = q[..., 1], q[..., 1] + q[..., 2]
    q234 = q23 + q[..., 3]
    r = arm.L2 * np.cos(q2) + arm.L3 * np.cos(q23) + arm.L4 * np.cos(q234)
    h = arm.L2 * np.sin(q2) + arm.L3 * np.sin(q23) + arm.L4 * np.sin(q234)
    return np.stack([r * np.cos(q[..., 0]), r * np.sin(q[..., 0]), arm.L1 + h], axis=-1)


def _q3_cos_bounds(arm: ArmConfig) -> tuple[float, float]:
    """Range of cos(q3) on the elbow-up branch (q3 <= 0) inside the q3 limits."""
    q3_lo = max(arm.q_min[2], -np.pi)
    q3_hi = min(arm.q_max[2], 0.0)
    return float(np.cos(q3_lo)), float(np.cos(q3_hi))


def inverse(
    xyz: np.ndarray, phi: np.ndarray | float = 0.0, arm: ArmConfig = DEFAULT_ARM
) -> IKResult:
    """Closed-form inverse kinematics (paper eq. 8, derived in the module docstring).

    Args:
        xyz: ``(..., 3)`` bat tip targets in the world frame, metres.
        phi: pitch of the last link, ``q2 + q3 + q4``, radians; a scalar or an
            array broadcastable to ``xyz.shape[:-1]``. 0 keeps the bat horizontal.
        arm: link lengths and joint limits.

    Returns:
        :class:`IKResult`: elbow-up joint angles within the limits, and whether
        the target was met without clamping. Finite input never gives NaN.
    """
    p = np.clip(np.asarray(xyz, dtype=float), -_INPUT_BOUND_M, _INPUT_BOUND_M)
    if p.shape[-1:] != (3,):
        raise ValueError(f"xyz must have shape (..., 3), got {p.shape}")
    phi = np.broadcast_to(np.asarray(phi, dtype=float), p.shape[:-1])
    x, y, z = p[..., 0], p[..., 1], p[..., 2]

    q1 = np.arctan2(y, x)
    r = np.hypot(x, y)
    s1 = r - arm.L4 * np.cos(phi)
    s2 = z - arm.L1 - arm.L4 * np.sin(phi)

    # Clamp the wrist onto the annulus that the elbow-up q3 range allows.
    c3_lo, c3_hi = _q3_cos_bounds(arm)
    L2, L3 = arm.L2, arm.L3
    rho = np.hypot(s1, s2)
    c3_raw = (rho**2 - L2**2 - L3**2) / (2.0 * L2 * L3)
    c3 = np.clip(c3_raw, c3_lo, c3_hi)
    wrist_ok = (c3_raw >= c3_lo - _REACH_TOL) & (c3_raw <= c3_hi + _REACH_TOL)
    rho_c = np.sqrt(np.maximum(L2**2 + L3**2 + 2.0 * L2 * L3 * c3, 0.0))
    degenerate = rho < 1e-12
    safe_rho = np.where(degenerate, 1.0, rho)
    s1c = np.where(degenerate, rho_c, s1 * rho_c / safe_rho)
    s2c = np.where(degenerate, 0.0, s2 * rho_c / safe_rho)

    s3 = -np.sqrt(np.maximum(1.0 - c3**2, 0.0))
    q3 = np.arctan2(s3, c3)
    q2 = np.arctan2(s2c, s1c) - np.arctan2(L3 * s3, L2 + L3 * c3)
    q4 = phi - q2 - q3
    q4 = np.mod(q4 + np.pi, 2.0 * np.pi) - np.pi

    q = np.stack([q1, q2, q3, q4], axis=-1)
    q_clipped = np.clip(q, arm.q_min, arm.q_max)
    limits_ok = np.all(np.abs(q_clipped - q) <= 1e-12, axis=-1)
    return IKResult(q_rad=q_clipped, reachable=wrist_ok & limits_ok)


def in_limits(q_rad: np.ndarray, arm: ArmConfig = DEFAULT_ARM) -> np.ndarray:
    """Whether each joint vector ``(..., 4)`` lies within the joint limits; ``(...,)`` bool."""
    q = np.asarray(q_rad, dtype=float)
    return np.all((q >= arm.q_min) & (q <= arm.q_max), axis=-1)
