"""The calibration markers' geometry: white squares and dark discs as flat triangle meshes.

:class:`~sim.world.World` builds them into two visual-only, static bodies when the scene has
:class:`~sim.config.MarkerConfig` (:data:`MARKER_BODIES`: one mesh and one colour each; a
body of two coloured shapes cannot be recoloured shape by shape, which the compositing renderer
does to hide the static scene, and a body with a link is drawn as a moving one); pure numpy here.
"""

from __future__ import annotations

import numpy as np

from sim.config import MarkerConfig

__all__ = ["MARKER_BODIES", "Mesh", "marker_meshes"]

MARKER_BODIES = ("markers", "marker_discs")
"""The markers' two bodies in :class:`~sim.world.World`: the white squares and the dark discs."""
Mesh = tuple[np.ndarray, np.ndarray]
"""A flat triangle mesh: vertices ``(V, 3)`` world metres, triangle indices ``(3T,)`` int,
counter-clockwise seen from above (facing +z)."""


def _squares(centres_xy: np.ndarray, half: float, z: float) -> Mesh:
    corners = np.array([[-1.0, -1.0], [1.0, -1.0], [1.0, 1.0], [-1.0, 1.0]]) * half
    xy = (centres_xy[:, None, :] + corners[None]).reshape(-1, 2)
    vertices = np.column_stack([xy, np.full(len(xy), z)])
    base = 4 * np.arange(len(centres_xy))[:, None]
    indices = (base + np.array([0, 1, 2, 0, 2, 3])[None]).reshape(-1)
    return vertices, indices


def _discs(centres_xy: np.ndarray, radius: float, z: float, segments: int) -> Mesh:
    """Each disc a fan of ``segments`` triangles about its centre (a regular polygon, whose
    area centroid is the centre)."""
    a = 2.0 * np.pi * np.arange(segments) / segments
    rim = radius * np.column_stack([np.cos(a), np.sin(a)])
    ring = np.concatenate([np.zeros((1, 2)), rim])  # the centre, then the rim
    xy = (centres_xy[:, None, :] + ring[None]).reshape(-1, 2)
    vertices = np.column_stack([xy, np.full(len(xy), z)])
    i = np.arange(segments)
    fan = np.column_stack([np.zeros(segments, int), 1 + i, 1 + (i + 1) % segments]).reshape(-1)
    base = (segments + 1) * np.arange(len(centres_xy))[:, None]
    return vertices, (base + fan[None]).reshape(-1)


def marker_meshes(markers: MarkerConfig, table_top_z: float) -> tuple[Mesh, Mesh]:
    """The squares' mesh and the discs' mesh of ``markers`` on a table top at ``table_top_z``.

    Raises:
        ValueError: no markers, a disc that does not fit its square, or fewer than 3 segments.
    """
    xy = np.asarray(markers.centres_xy, dtype=float).reshape(-1, 2)
    if len(xy) == 0:
        raise ValueError("MarkerConfig.centres_xy is empty: give the markers' centres or leave markers=None")
    if not 0.0 < markers.disc_radius_m < markers.square_half_m:
        raise ValueError(f"marker disc radius {markers.disc_radius_m} m must be positive and under the "
                         f"square's half side {markers.square_half_m} m")
    if markers.disc_segments < 3 or not 0.0 < markers.square_lift_m < markers.disc_lift_m:
        raise ValueError("markers need disc_segments >= 3 and 0 < square_lift_m < disc_lift_m")
    squares = _squares(xy, markers.square_half_m, table_top_z + markers.square_lift_m)
    discs = _discs(xy, markers.disc_radius_m, table_top_z + markers.disc_lift_m, markers.disc_segments)
    return squares, discs

