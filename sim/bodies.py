"""The bodies of a :class:`~sim.world.World`, each built on its PyBullet client from the scene:
the arm (its URDF), the table, the ball, the bucket, a level's calibration markers and obstacle
posts, and the static primitives (boxes, spheres, flat textured rectangles) the stager and the
distractors add. Each function returns the new body's id (or ``(name, id)`` pairs); the world
names and labels them. The calls' order fixes the ids, so the world builds them in one order.
"""

from __future__ import annotations

import os
import tempfile
from collections.abc import Callable, Sequence
from typing import Any

from sim._quiet import quiet_c_output
from sim.config import SceneConfig
from sim.markers import MARKER_BODIES, marker_meshes
from sim.urdf import arm_urdf

with quiet_c_output():  # pybullet prints its build time (to fd 2) when first imported
    import pybullet as pb

__all__ = ["arm_body", "ball_body", "bucket_body", "marker_bodies", "obstacle_bodies", "rectangles_body",
           "sphere_body", "static_boxes", "table_body"]


def static_boxes(c: Any, half_extents: Sequence[Sequence[float]], offsets: Sequence[Sequence[float]],
                 rgbas: Sequence[Sequence[float]], position: Sequence[float], collide: bool = True) -> int:
    """One static body of boxes (``collide=False``: visual only)."""
    n = len(half_extents)
    col = c.createCollisionShapeArray(
        [pb.GEOM_BOX] * n, halfExtents=half_extents, collisionFramePositions=offsets
    ) if collide else -1
    vis = c.createVisualShapeArray(
        [pb.GEOM_BOX] * n,
        halfExtents=half_extents,
        visualFramePositions=offsets,
        rgbaColors=rgbas,
    )
    return c.createMultiBody(0.0, col, vis, list(position))


def sphere_body(c: Any, radius: float, xyz: Sequence[float], rgba: Sequence[float], collide: bool = True) -> int:
    """A static sphere of ``radius`` metres."""
    col = c.createCollisionShape(pb.GEOM_SPHERE, radius=radius) if collide else -1
    vis = c.createVisualShape(pb.GEOM_SPHERE, radius=radius, rgbaColor=list(rgba))
    return c.createMultiBody(0.0, col, vis, list(xyz))


def rectangles_body(c: Any, rects_xy: Sequence[tuple[float, float, float, float]], z: float,
                    uv_of: Callable[[float, float], tuple[float, float]], rgba: Sequence[float]) -> int:
    """One visual-only body of flat rectangles ``(x0, y0, x1, y1)`` facing +z at height ``z``,
    textured at ``uv_of(x, y)``."""
    vertices, uvs, indices = [], [], []
    for x0, y0, x1, y1 in rects_xy:
        k = len(vertices)
        for x, y in ((x0, y0), (x1, y0), (x1, y1), (x0, y1)):  # counter-clockwise from above
            vertices.append([float(x), float(y), float(z)])
            uvs.append([float(t) for t in uv_of(x, y)])
        indices += [k, k + 1, k + 2, k, k + 2, k + 3]
    vis = c.createVisualShape(pb.GEOM_MESH, vertices=vertices, indices=indices, uvs=uvs,
                              normals=[[0.0, 0.0, 1.0]] * len(vertices), rgbaColor=list(rgba))
    return c.createMultiBody(0.0, -1, vis, [0.0, 0.0, 0.0])


def arm_body(c: Any, scene: SceneConfig) -> int:
    """The arm from its URDF (:func:`sim.urdf.arm_urdf`), fixed at the origin, its joints undamped."""
    fd, path = tempfile.mkstemp(suffix=".urdf", prefix="armstrike_")
    try:
        with os.fdopen(fd, "w") as f:
            f.write(arm_urdf(scene.arm))
        body = c.loadURDF(path, [0, 0, 0], useFixedBase=True)
    finally:
        os.unlink(path)
    restitution = scene.contacts.arm_restitution
    for j in range(-1, c.getNumJoints(body)):
        extra = {"restitution": restitution} if restitution else {}
        if j >= 0:
            extra |= {"linearDamping": 0.0, "angularDamping": 0.0}
        if extra:
            c.changeDynamics(body, j, **extra)
    return body


def table_body(c: Any, scene: SceneConfig) -> int:
    """The table top, a static box."""
    t = scene.table
    half = [(t.x_max - t.x_min) / 2.0, t.half_width, t.thickness / 2.0]
    centre = [(t.x_max + t.x_min) / 2.0, 0.0, t.top_z - t.thickness / 2.0]
    body = static_boxes(c, [half], [[0.0, 0.0, 0.0]], [t.rgba], centre)
    c.changeDynamics(body, -1, lateralFriction=t.lateral_friction, restitution=t.restitution)
    return body


def ball_body(c: Any, scene: SceneConfig) -> int:
    """The ball at its start, with its mass, frictions, restitution and damping."""
    b = scene.ball
    col = c.createCollisionShape(pb.GEOM_SPHERE, radius=b.radius)
    vis = c.createVisualShape(pb.GEOM_SPHERE, radius=b.radius, rgbaColor=b.rgba)
    body = c.createMultiBody(b.mass, col, vis, list(scene.ball_start_xyz))
    c.changeDynamics(
        body,
        -1,
        lateralFriction=b.lateral_friction,
        rollingFriction=b.rolling_friction,
        spinningFriction=b.spinning_friction,
        restitution=b.restitution,
        linearDamping=b.linear_damping,
        angularDamping=b.angular_damping,
    )
    return body


def bucket_body(c: Any, scene: SceneConfig) -> int:
    """The bucket: a floor and four walls, one static body."""
    k = scene.bucket
    w, h, e = k.wall_thickness, k.height, k.outer_half_extent
    halves = [
        [e, e, w / 2.0],  # floor
        [w / 2.0, e, h / 2.0],  # near wall (-x)
        [w / 2.0, e, h / 2.0],  # far wall (+x)
        [e - w, w / 2.0, h / 2.0],  # side wall (-y)
        [e - w, w / 2.0, h / 2.0],  # side wall (+y)
    ]
    offsets = [
        [0.0, 0.0, -h / 2.0 + w / 2.0],
        [-e + w / 2.0, 0.0, 0.0],
        [e - w / 2.0, 0.0, 0.0],
        [0.0, -e + w / 2.0, 0.0],
        [0.0, e - w / 2.0, 0.0],
    ]
    body = static_boxes(c, halves, offsets, [k.rgba] * 5, list(k.centre_xyz))
    c.changeDynamics(body, -1, lateralFriction=k.lateral_friction, restitution=k.restitution)
    return body


def marker_bodies(c: Any, scene: SceneConfig) -> list[tuple[str, int]]:
    """The calibration markers (none for a level without them): two visual-only static bodies,
    one mesh each, the white squares and the dark discs (:data:`sim.markers.MARKER_BODIES`)."""
    m = scene.markers
    if m is None:
        return []
    out = []
    for name, (vertices, indices), rgba in zip(MARKER_BODIES, marker_meshes(m, scene.table.top_z),
                                               (m.square_rgba, m.disc_rgba), strict=True):
        vis = c.createVisualShape(pb.GEOM_MESH, vertices=vertices.tolist(), indices=indices.tolist(),
                                  normals=[[0.0, 0.0, 1.0]] * len(vertices), rgbaColor=list(rgba))
        out.append((name, c.createMultiBody(0.0, -1, vis, [0.0, 0.0, 0.0])))
    return out


def obstacle_bodies(c: Any, scene: SceneConfig, parked_z: float) -> list[tuple[str, int]]:
    """One static upright cylinder per obstacle slot and radius (none for a level without
    obstacles), parked at ``parked_z`` (:meth:`sim.world.World.place_obstacles` stands them)."""
    o = scene.obstacles
    if o is None:
        return []
    out = []
    for slot in range(o.slots):
        for k, r in enumerate(o.radii_m):
            col = c.createCollisionShape(pb.GEOM_CYLINDER, radius=r, height=o.height_m)
            vis = c.createVisualShape(pb.GEOM_CYLINDER, radius=r, length=o.height_m, rgbaColor=list(o.rgba))
            out.append((o.name(slot, k), c.createMultiBody(0.0, col, vis, [0.0, 0.0, parked_z])))
    return out
