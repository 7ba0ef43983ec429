"""A second, light PyBullet client for the compositor's moving pass, measured by ``sim render-benchmark``.

:class:`LightClientRenderer` is :class:`~sim.compositor.WindowRenderer` with one change: the
moving links (ball, arm) are drawn in a DIRECT client of their own, rebuilt from the world's
``getVisualShapeData`` (one body per link, its shapes, frames and colours, the textures the
stager applied), their poses copied from the world at each call, links out of the window
hidden there. Nothing in the world is hidden or recoloured, so no colour has to be given back.
It is the issue's "light second client"; the bench puts it beside TinyRenderer and the
compositor (``docs`` and CHANGELOG give the verdict).
"""

from __future__ import annotations

import tempfile
from collections.abc import Callable
from pathlib import Path
from types import SimpleNamespace

import imageio.v3 as iio
import numpy as np

from kinematics import CameraConfig
from sim._quiet import quiet_c_output
from sim.camera import LightConfig, render_raw
from sim.compositor import WindowRenderer, _Shape
from sim.world import World

with quiet_c_output():  # pybullet prints its build time (to fd 2) when first imported
    import pybullet as pb
    from pybullet_utils.bullet_client import BulletClient

__all__ = ["LightClientRenderer"]

TextureOf = Callable[[int], tuple[object, np.ndarray] | None]
"""A world body id's texture: a key that changes with it and its image ``(h, w, 3)`` uint8; None: none."""


class LightClientRenderer(WindowRenderer):
    """:class:`~sim.compositor.WindowRenderer` whose moving bodies live in a second client.

    Args:
        world: the world to look at.
        texture_of: each moving body's texture (PyBullet cannot say which texture a shape has).
        tile_px, cache_size: as :class:`~sim.compositor.WindowRenderer`'s.

    Raises:
        ValueError: a moving shape is a mesh or a plane (only primitives are rebuilt).
    """

    def __init__(self, world: World, texture_of: TextureOf, tile_px: int = 32, cache_size: int = 4) -> None:
        super().__init__(world, tile_px, cache_size)
        self.texture_of = texture_of
        with quiet_c_output():
            self._light = BulletClient(connection_mode=pb.DIRECT)
        self._shim = SimpleNamespace(client=self._light)
        self._built: tuple[int, ...] = ()
        self._link_bodies: list[int] = []
        self._state: list[tuple] = []
        self._ids = np.full(1, -1, np.int64)
        self._textures: dict[object, int] = {}
        self._tmp = tempfile.TemporaryDirectory(prefix="armstrike_light_")

    def close(self) -> None:
        """Disconnect the second client."""
        self._light.disconnect()
        self._tmp.cleanup()

    def _build(self, moving: tuple[int, ...]) -> None:
        """One body a moving link in the light client, its shapes and frames as the world's."""
        c = self._light
        c.resetSimulation()
        self._link_bodies, self._state, main_of = [], [], {}
        for body in moving:
            by_link: dict[int, list] = {}
            for s in pb.getVisualShapeData(body, physicsClientId=self._cid):
                by_link.setdefault(s[1], []).append(s)
            for shapes in by_link.values():
                kinds = [s[2] for s in shapes]
                if any(k not in (pb.GEOM_SPHERE, pb.GEOM_BOX, pb.GEOM_CYLINDER, pb.GEOM_CAPSULE) for k in kinds):
                    raise ValueError(f"body {body} has a mesh or plane visual: the light client rebuilds primitives only")
                vis = c.createVisualShapeArray(
                    shapeTypes=kinds, radii=[s[3][0] if s[2] == pb.GEOM_SPHERE else s[3][1] for s in shapes],
                    halfExtents=[[d / 2 for d in s[3]] for s in shapes], lengths=[s[3][0] for s in shapes],
                    visualFramePositions=[s[5] for s in shapes], visualFrameOrientations=[s[6] for s in shapes])
                lb = c.createMultiBody(0, -1, vis, [0.0, 0.0, -10.0])
                self._link_bodies.append(lb)
                self._state.append(())
                main_of[lb] = body
        self._ids = np.full(max(main_of, default=0) + 2, -1, np.int64)
        for lb, body in main_of.items():
            self._ids[lb + 1] = body
        self._built = moving

    def _texture(self, key: object, image: np.ndarray) -> int:
        """The light client's id of a texture, loaded once."""
        if key not in self._textures:
            path = Path(self._tmp.name) / f"t{len(self._textures)}.png"
            iio.imwrite(path, image)
            self._textures[key] = self._light.loadTexture(str(path))
        return self._textures[key]

    def _draw_moving(self, cam: CameraConfig, light: LightConfig, size: tuple[int, int], proj: np.ndarray,
                     static_shapes: list[_Shape], links: list[list[_Shape]], poses: list[tuple],
                     seen: list[bool]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The moving links in ``seen``, drawn in the light client; body ids given back as the world's."""
        moving = self._split[1]
        if self._built != moving:
            self._build(moving)
        c = self._light
        for i, (entries, pose, keep) in enumerate(zip(links, poses, seen, strict=True)):
            lb = self._link_bodies[i]
            tex = self.texture_of(entries[0][0])
            want = (tuple(e[3] for e in entries), None if tex is None else tex[0], keep)
            if want != self._state[i]:
                tid = -1 if tex is None else self._texture(*tex)
                for _, _, index, rgba in entries:
                    extra = {"textureUniqueId": tid} if tid >= 0 else {}
                    c.changeVisualShape(lb, -1, shapeIndex=index, rgbaColor=[*rgba[:3], rgba[3] if keep else 0.0],
                                        **extra)
                self._state[i] = want
            if keep:
                c.resetBasePositionAndOrientation(lb, pose[0], pose[1])
        rgb, seg, depth_m = render_raw(self._shim, cam, light, size[0], size[1], proj)  # type: ignore[arg-type]
        return rgb, self._ids[seg + 1], depth_m
