"""Renders whose cost follows what moves: the static scene drawn once, the moving bodies each time.

TinyRenderer pays for every triangle of every body at every call, so a window of the sensor
costs nearly as much per pixel as the full frame, and most of that is the table, the floor,
the bucket and the distractors, which do not move during an episode. :class:`WindowRenderer`
draws the static bodies once per scene into a cached background and, at each render, only
the moving bodies (those with mass or joints: the ball, the arm), then puts each moving
pixel in front of the background where its depth is nearer.

A shape is hidden for one TinyRenderer call by setting its colour's alpha to 0 (TinyRenderer
then skips it: no colour, depth or segmentation) and its colour is set back before the call
returns; nothing of the physics is touched. Which bodies are static is read from the world
(mass 0, no joints), so a body added later is picked up; the background is keyed by the
camera, the light and every static body's pose and looks, read at each call, so a moved or
re-textured body is drawn again without anyone saying so.
"""

from __future__ import annotations

from collections import OrderedDict
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass

import numpy as np

from kinematics import CameraConfig
from sim._quiet import quiet_c_output
from sim.camera import Frame, LightConfig, render, render_raw, render_window, window_projection
from sim.world import World

with quiet_c_output():  # pybullet prints its build time (to fd 2) when first imported
    import pybullet as pb

__all__ = ["WindowRenderer"]

_Shape = tuple[int, int, int, tuple[float, ...]]
"""One visual shape: body id, link index, index among that link's shapes, its RGBA."""


@dataclass
class _Background:
    """The static bodies through one camera and light: full-size buffers, filled tile by tile
    (or at once, for full frames)."""

    rgb: np.ndarray
    seg: np.ndarray
    depth_m: np.ndarray
    done: np.ndarray
    """``(rows, cols)`` bool: which tiles are drawn."""


class WindowRenderer:
    """Frames and windows of ``world`` at the cost of its moving bodies, pixel for pixel
    :func:`sim.render`'s and :func:`sim.render_window`'s.

    A full frame (``box=None``) composites the moving bodies, drawn through the full frame's
    projection, over a background drawn the same way: the pixels are :func:`sim.render`'s.
    A window composites them, drawn through the window's frustum, over background tiles of
    ``tile_px`` squares, each drawn once through its own frustum: the pixels are a
    :func:`sim.render_window`'s, the full frame's up to TinyRenderer's rounding on rare edge
    pixels (``tests/sim/test_compositor.py``). A tile's pixels depend on the scene only, never
    on which windows came before. With shadows on (a body's shadow falls on others), every
    call is a plain TinyRenderer render.

    Args:
        world: the world to look at; the renderer never changes its state.
        tile_px: side of the background's tiles, pixels (8 or more).
        cache_size: how many backgrounds (camera, light, static scene) to keep.

    Raises:
        ValueError: ``tile_px`` under 8 or ``cache_size`` under 1.
    """

    def __init__(self, world: World, tile_px: int = 32, cache_size: int = 4) -> None:
        if tile_px < 8 or cache_size < 1:
            raise ValueError(f"tile_px={tile_px}, cache_size={cache_size}: use tile_px >= 8 and cache_size >= 1")
        self.world, self.tile_px, self.cache_size = world, int(tile_px), int(cache_size)
        self._cid = world.client._client  # pybullet's own functions: BulletClient's wrapper costs a call each
        self._cache: OrderedDict[tuple, _Background] = OrderedDict()
        self._split: tuple[int, tuple[int, ...], tuple[int, ...]] = (-1, (), ())
        self.background_renders = 0
        """How many TinyRenderer calls drew background (tiles or full frames) so far."""

    def render(self, camera: CameraConfig | None = None, light: LightConfig | None = None,
               box: tuple[int, int, int, int] | None = None) -> Frame:
        """The full frame (``box=None``) or the window ``box = (u0, v0, w, h)`` of ``camera``.

        Args:
            camera: the full frame's camera; defaults to ``world.scene.camera``.
            light: lighting; defaults to :class:`~sim.camera.LightConfig`.
            box: ``(u0, v0, w, h)`` in the full frame's pixel grid, inside it.

        Returns:
            A :class:`~sim.camera.Frame` as :func:`sim.render` or :func:`sim.render_window` gives it.

        Raises:
            ValueError: the box is empty or not inside the full frame.
        """
        world = self.world
        cam = camera if camera is not None else world.scene.camera
        lt = light if light is not None else LightConfig()
        if lt.shadow:
            return render(world, cam, lt) if box is None else render_window(world, cam, lt, box)
        if box is None:
            u0, v0, w, h = 0, 0, cam.width, cam.height
            K, proj = cam.K, cam.projection_matrix
        else:
            K, proj = window_projection(cam, box)
            u0, v0, w, h = (int(b) for b in box)
        moving, static = self._bodies()
        static_shapes, signature = self._static_scene(static)
        bg = self._background(cam, lt, box is None, signature, moving, (u0, v0, w, h))
        with self._hidden(static_shapes):
            rgb, seg, depth_m = render_raw(world, cam, lt, w, h, proj)
        crop = np.s_[v0:v0 + h, u0:u0 + w]
        front = (seg >= 0) & (depth_m < bg.depth_m[crop])
        rgb = np.where(front[..., None], rgb, bg.rgb[crop])
        seg = np.where(front, seg, bg.seg[crop])
        depth_m = np.where(front, depth_m, bg.depth_m[crop])
        lut = world.class_lut()
        mask = lut[np.clip(seg, -1, len(lut) - 2) + 1]
        return Frame(rgb=rgb, mask=mask, depth_m=depth_m, K=K, T_cam_world=cam.T_cam_world)

    # ------------------------------------------------------------------ the scene
    def _bodies(self) -> tuple[tuple[int, ...], tuple[int, ...]]:
        """The moving bodies (mass or joints) and the static ones, read again when bodies are added."""
        cid = self._cid
        n = pb.getNumBodies(physicsClientId=cid)
        if self._split[0] != n:
            ids = [pb.getBodyUniqueId(i, physicsClientId=cid) for i in range(n)]
            moves = {b: pb.getNumJoints(b, physicsClientId=cid) > 0
                     or pb.getDynamicsInfo(b, -1, physicsClientId=cid)[0] > 0.0 for b in ids}
            self._split = (n, tuple(b for b in ids if moves[b]), tuple(b for b in ids if not moves[b]))
        return self._split[1], self._split[2]

    def _shapes(self, bodies: Sequence[int]) -> tuple[list[_Shape], tuple]:
        """The visual shapes of ``bodies`` and their visual data (geometry, frame, colour, texture)."""
        cid, flags = self._cid, pb.VISUAL_SHAPE_DATA_TEXTURE_UNIQUE_IDS
        data = tuple(pb.getVisualShapeData(b, flags=flags, physicsClientId=cid) for b in bodies)
        shapes: list[_Shape] = []
        for body_data in data:
            count: dict[int, int] = {}
            for s in body_data:
                body, link, rgba = s[0], s[1], tuple(s[7])
                shapes.append((body, link, count.get(link, 0), rgba))
                count[link] = count.get(link, 0) + 1
        return shapes, data

    def _static_scene(self, static: Sequence[int]) -> tuple[list[_Shape], tuple]:
        """The static shapes and the scene's signature: their looks and every static body's pose."""
        shapes, data = self._shapes(static)
        return shapes, (data, tuple(pb.getBasePositionAndOrientation(b, physicsClientId=self._cid) for b in static))

    @contextmanager
    def _hidden(self, shapes: Sequence[_Shape]) -> Iterator[None]:
        """Make ``shapes`` invisible to TinyRenderer for the block, then give them their colours back."""
        cid = self._cid
        try:
            for body, link, index, rgba in shapes:
                pb.changeVisualShape(body, link, shapeIndex=index, rgbaColor=[*rgba[:3], 0.0], physicsClientId=cid)
            yield
        finally:
            for body, link, index, rgba in shapes:
                pb.changeVisualShape(body, link, shapeIndex=index, rgbaColor=rgba, physicsClientId=cid)

    # ------------------------------------------------------------------ the background
    def _background(self, cam: CameraConfig, light: LightConfig, full: bool, signature: tuple,
                    moving: Sequence[int], box: tuple[int, int, int, int]) -> _Background:
        """The background of this scene with the tiles under ``box`` drawn (all of it for ``full``)."""
        key = (cam, light, full, signature)
        bg = self._cache.get(key)
        if bg is None:
            t = self.tile_px
            bg = _Background(rgb=np.zeros((cam.height, cam.width, 3), np.uint8),
                             seg=np.full((cam.height, cam.width), -1, np.int64),
                             depth_m=np.zeros((cam.height, cam.width), np.float32),
                             done=np.zeros((-(-cam.height // t), -(-cam.width // t)), bool))
            self._cache[key] = bg
            while len(self._cache) > self.cache_size:
                self._cache.popitem(last=False)
        self._cache.move_to_end(key)
        u0, v0, w, h = box
        t = self.tile_px
        rows, cols = np.s_[v0 // t:(v0 + h - 1) // t + 1], np.s_[u0 // t:(u0 + w - 1) // t + 1]
        if bg.done[rows, cols].all():
            return bg
        with self._hidden(self._shapes(moving)[0]):
            if full:
                bg.rgb[:], bg.seg[:], bg.depth_m[:] = render_raw(self.world, cam, light, cam.width, cam.height,
                                                                 cam.projection_matrix)
                bg.done[:] = True
                self.background_renders += 1
            else:
                for r, col in zip(*np.nonzero(~bg.done[rows, cols]), strict=True):
                    self._draw_tile(bg, cam, light, rows.start + int(r), cols.start + int(col))
        return bg

    def _draw_tile(self, bg: _Background, cam: CameraConfig, light: LightConfig, row: int, col: int) -> None:
        """Draw tile ``(row, col)`` of ``bg`` through its own frustum (the frame's edge tiles are cut)."""
        t = self.tile_px
        u0, v0 = col * t, row * t
        w, h = min(t, cam.width - u0), min(t, cam.height - v0)
        _, proj = window_projection(cam, (u0, v0, w, h))
        tile = np.s_[v0:v0 + h, u0:u0 + w]
        bg.rgb[tile], bg.seg[tile], bg.depth_m[tile] = render_raw(self.world, cam, light, w, h, proj)
        bg.done[row, col] = True
        self.background_renders += 1
