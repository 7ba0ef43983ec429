"""The staged floor: the quad that leaves out the part under the table looks like the
full 3 m square it replaces, textured or plain (up to a few texel-edge pixels); the
distractor spheres are never the size of a ball."""

from __future__ import annotations

import dataclasses

import pybullet as pb
import pytest

from sim import World, render
from sim.randomization import PRESETS
from sim.stager import (
    _FLOOR_CENTRE_X,
    _FLOOR_HALF,
    _FLOOR_Z,
    TEXTURE_KINDS,
    Appearance,
    SceneStager,
)


@pytest.mark.parametrize("kind, fov_deg", [(k, 31.0) for k in TEXTURE_KINDS] + [("checker", 75.0)])
def test_floor_quad_renders_like_the_full_square(kind: str, fov_deg: float) -> None:
    w = World()
    try:
        stager = SceneStager(w, None)
        assert w.client.getVisualShapeData(w.bodies["floor"])[0][2] == pb.GEOM_MESH  # not the old box
        look = Appearance(rgba=(0.8, 0.6, 0.9, 1.0), texture=kind, variant=1)
        stager._appear("floor", look)
        # the default camera, and a wide one that sees floor on every side of the table
        cam = dataclasses.replace(w.scene.camera, fov_deg=fov_deg)
        quad = render(w, cam)
        c = w.client
        vis = c.createVisualShape(pb.GEOM_BOX, halfExtents=[_FLOOR_HALF, _FLOOR_HALF, 0.01])
        box = c.createMultiBody(0.0, -1, vis, [_FLOOR_CENTRE_X, 0.0, _FLOOR_Z])
        tex = stager.textures[(kind, 0 if kind == "plain" else 1)]
        c.changeVisualShape(box, -1, rgbaColor=list(look.rgba), textureUniqueId=tex)
        w.set_base_pose("floor", (0.0, 0.0, -50.0))
        square = render(w, cam)
        assert (quad.mask == 0).sum() > 1000  # the floor is in view
        # the same texels, up to rounding where a texel edge crosses a pixel centre
        differ = (quad.rgb != square.rgb).any(-1)
        assert differ.sum() <= 16, f"{differ.sum()} pixels differ"
        if fov_deg > 60:
            assert (quad.mask == 0).sum() > 0.3 * quad.mask.size
    finally:
        w.close()


def _closest_to_a_ball_mm(sizes: list[float]) -> float:
    radii = {r for cfg in PRESETS.values() for r in cfg.ball_radii}
    return 1000 * min(abs(s - r) for s in sizes for r in radii)


def test_distractor_spheres_are_clear_of_every_ball_radius() -> None:
    w = World()
    try:
        slots = max(max(cfg.max_distractors for cfg in PRESETS.values()), 4)
        stager = SceneStager(w, PRESETS["full"].ball_radii, distractor_slots=slots)
        radii = [w.client.getVisualShapeData(w.bodies[f"distractor_sphere{i}"])[0][3][0] for i in range(slots)]
        assert radii == pytest.approx([stager.sizes[i] for i in range(slots)])
        assert _closest_to_a_ball_mm(radii) > 2.0  # mm: a distractor sphere is never a second ball
        assert _closest_to_a_ball_mm([0.010, 0.0285]) < 2.0  # the check sees one that would be
    finally:
        w.close()
