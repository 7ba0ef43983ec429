"""Write the arm's URDF from the same :class:`~kinematics.ArmConfig` that kinematics uses.

Link frames coincide with the DH frames: URDF link ``link{i}`` (i = 1..4) is
DH frame ``i-1`` turned by ``q_i`` about its z axis, so the fixed child
``bat_tip`` is DH frame 4 and PyBullet's pose for it equals
``kinematics.forward(q).frames[..., 4, :, :]``.
"""

from __future__ import annotations

import math

from kinematics import ArmConfig

__all__ = ["arm_urdf", "TIP_LINK_INDEX", "JOINT_INDICES"]

JOINT_INDICES = (0, 1, 2, 3)
"""PyBullet joint indices of q1..q4."""
TIP_LINK_INDEX = 4
"""PyBullet link index of the ``bat_tip`` frame (DH frame 4)."""

_BASE_RADIUS = 0.06
_BASE_BOTTOM_Z = -0.025
_BASE_TOP_Z = 0.03
_ARM_RGBA = "0.80 0.80 0.82 1"
_BAT_RGBA = "0.75 0.55 0.30 1"


def _cylinder_inertia(mass: float, radius: float, length: float) -> tuple[float, float, float]:
    """Principal inertia (about the axis, and about a diameter through the centre)."""
    axial = 0.5 * mass * radius**2
    transverse = mass * (3.0 * radius**2 + length**2) / 12.0
    return axial, transverse, transverse


def _inertial(mass: float, xyz: str, ixx: float, iyy: float, izz: float) -> str:
    return (
        f'<inertial><origin xyz="{xyz}" rpy="0 0 0"/><mass value="{mass:.6g}"/>'
        f'<inertia ixx="{ixx:.6g}" ixy="0" ixz="0" iyy="{iyy:.6g}" iyz="0" izz="{izz:.6g}"/>'
        "</inertial>"
    )


def _shape(kind: str, geometry: str, xyz: str, rpy: str, rgba: str) -> str:
    # URDF materials are global by name: one name per colour.
    name = "rgba_" + rgba.replace(" ", "_").replace(".", "")
    material = f'<material name="{name}"><color rgba="{rgba}"/></material>' if kind == "visual" else ""
    return (
        f'<{kind}><origin xyz="{xyz}" rpy="{rpy}"/><geometry>{geometry}</geometry>'
        f"{material}</{kind}>"
    )


def _both(geometry: str, xyz: str, rpy: str, rgba: str) -> str:
    return _shape("visual", geometry, xyz, rpy, rgba) + _shape(
        "collision", geometry, xyz, rpy, rgba
    )


def _x_cylinder(radius: float, x0: float, x1: float, rgba: str) -> str:
    """A cylinder along the link's x axis from ``x0`` to ``x1``."""
    geometry = f'<cylinder radius="{radius:.6g}" length="{x1 - x0:.6g}"/>'
    return _both(geometry, f"{(x0 + x1) / 2:.6g} 0 0", f"0 {math.pi / 2:.9f} 0", rgba)


def _joint(i: int, parent: str, child: str, xyz: str, rpy: str, arm: ArmConfig) -> str:
    return (
        f'<joint name="q{i}" type="revolute"><parent link="{parent}"/><child link="{child}"/>'
        f'<origin xyz="{xyz}" rpy="{rpy}"/><axis xyz="0 0 1"/>'
        f'<limit lower="{arm.q_min[i - 1]:.9f}" upper="{arm.q_max[i - 1]:.9f}" '
        f'effort="{arm.max_force[i - 1]:.6g}" velocity="{arm.max_velocity[i - 1]:.6g}"/>'
        '<dynamics damping="0.0" friction="0.0"/></joint>'
    )


def arm_urdf(arm: ArmConfig) -> str:
    """The arm as a URDF document (primitives only, so TinyRenderer stays fast).

    Args:
        arm: link lengths, joint limits, link radii and the bat's shape.

    Returns:
        The URDF XML text. Load it with ``useFixedBase=True`` at the origin.
    """
    r = arm.link_radius
    bat = arm.bat
    m1, m2, m3 = arm.link_masses
    base_len = _BASE_TOP_Z - _BASE_BOTTOM_Z
    base_geom = f'<cylinder radius="{_BASE_RADIUS}" length="{base_len:.6g}"/>'
    col_len = arm.L1 - _BASE_TOP_Z
    col_geom = f'<cylinder radius="{r:.6g}" length="{col_len:.6g}"/>'
    shoulder = f'<sphere radius="{1.3 * r:.6g}"/>'

    parts = ['<?xml version="1.0"?>', '<robot name="armstrike_arm">']
    parts.append(
        '<link name="base">'
        + _both(base_geom, f"0 0 {(_BASE_TOP_Z + _BASE_BOTTOM_Z) / 2:.6g}", "0 0 0", _ARM_RGBA)
        + _inertial(2.0, "0 0 0", 0.01, 0.01, 0.01)
        + "</link>"
    )
    ia, it, _ = _cylinder_inertia(m1, r, col_len)
    parts.append(
        '<link name="link1">'
        + _both(col_geom, f"0 0 {_BASE_TOP_Z + col_len / 2:.6g}", "0 0 0", _ARM_RGBA)
        + _both(shoulder, f"0 0 {arm.L1:.6g}", "0 0 0", _ARM_RGBA)
        + _inertial(m1, f"0 0 {arm.L1 / 2:.6g}", it, it, ia)
        + "</link>"
    )
    for i, (length, mass) in enumerate(((arm.L2, m2), (arm.L3, m3)), start=2):
        ia, it, _ = _cylinder_inertia(mass, r, length)
        parts.append(
            f'<link name="link{i}">'
            + _x_cylinder(r, 0.0, length, _ARM_RGBA)
            + _both(shoulder, f"{length:.6g} 0 0", "0 0 0", _ARM_RGBA)
            + _inertial(mass, f"{length / 2:.6g} 0 0", ia, it, it)
            + "</link>"
        )
    handle_end = arm.L4 - bat.barrel_length
    tip_sphere = f'<sphere radius="{bat.barrel_radius:.6g}"/>'
    ia, it, _ = _cylinder_inertia(bat.mass, bat.barrel_radius, arm.L4)
    parts.append(
        '<link name="link4">'
        + _x_cylinder(bat.handle_radius, 0.0, handle_end, _BAT_RGBA)
        + _x_cylinder(bat.barrel_radius, handle_end, arm.L4, _BAT_RGBA)
        + _both(tip_sphere, f"{arm.L4:.6g} 0 0", "0 0 0", _BAT_RGBA)
        + _inertial(bat.mass, f"{(handle_end + arm.L4) / 2:.6g} 0 0", ia, it, it)
        + "</link>"
    )
    parts.append(
        '<link name="bat_tip">' + _inertial(1e-4, "0 0 0", 1e-9, 1e-9, 1e-9) + "</link>"
    )
    parts.append(_joint(1, "base", "link1", "0 0 0", "0 0 0", arm))
    parts.append(_joint(2, "link1", "link2", f"0 0 {arm.L1:.9f}", f"{math.pi / 2:.12f} 0 0", arm))
    parts.append(_joint(3, "link2", "link3", f"{arm.L2:.9f} 0 0", "0 0 0", arm))
    parts.append(_joint(4, "link3", "link4", f"{arm.L3:.9f} 0 0", "0 0 0", arm))
    parts.append(
        '<joint name="tip" type="fixed"><parent link="link4"/><child link="bat_tip"/>'
        f'<origin xyz="{arm.L4:.9f} 0 0" rpy="0 0 0"/></joint>'
    )
    parts.append("</robot>")
    return "\n".join(parts)
