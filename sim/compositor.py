"""Renders whose cost follows what moves: the static scene drawn once, the moving bodies each time.

TinyRenderer pays for every triangle of every body at every call, so a window of the sensor
costs nearly as much per pixel as the full frame, and most of that is the table, the floor,
the bucket and the distractors, which do not move during an episode. :class:`WindowRenderer`
draws the static bodies once per scene into a cached background and, at each render, only
the moving bodies (those with mass or joints: the ball, the arm), then puts each moving
pixel in front of the background where its depth is nearer.

A shape is hidden for one TinyRenderer call by setting its colour's alpha to 0 (TinyRenderer
then skips it: no colour, depth or segmentation) and its colour is set back before the call
returns; nothing of the physics is touched. A moving shape whose bounding sphere cannot reach
the window (:func:`kinematics.culling.spheres_in_window`) is hidden as well: TinyRenderer pays
about 12 us for each shape it is given, on screen or not, and the arm has ten. Which bodies are
static is read from the world (mass 0, no joints), so a body added later is picked up; the
background is keyed by the camera, the light and every static body's pose and colours, read at
each call, so a moved or recoloured body is drawn again without anyone saying so (a texture
changed under an unchanged colour is not seen: PyBullet does not report textures).
"""

from __future__ import annotations

from collections import OrderedDict
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass

import numpy as np

from kinematics import CameraConfig
from kinematics.culling import spheres_in_window
from sim._quiet import quiet_c_output
from sim.camera import Frame, LightConfig, render, render_raw, render_window, window_projection
from sim.world import World

with quiet_c_output():  # pybullet prints its build time (to fd 2) when first imported
    import pybullet as pb

__all__ = ["WindowRenderer"]

_Shape = tuple[int, int, int, tuple[float, ...]]
"""One visual shape: body id, link index, index among that link's shapes (-1: all of them), its RGBA."""


@dataclass(frozen=True)
class _Bounds:
    """The moving links' bounding spheres, each about the link's centre of mass."""

    links: tuple[tuple[int, tuple[int, ...]], ...]
    """Per moving body: its id and its links with shapes (-1: the base), in the order of the radii."""
    radius_m: np.ndarray
    """``(n,)`` radii, metres (inf: never culled)."""


def _bounding_radius(geometry: int, dims: Sequence[float]) -> float:
    """Radius of a sphere about a visual shape's frame origin that holds the shape, metres."""
    if geometry == pb.GEOM_SPHERE:
        return float(dims[0])
    if geometry == pb.GEOM_BOX:  # full extents
        return 0.5 * float(np.linalg.norm(dims))
    if geometry == pb.GEOM_CYLINDER:  # (length, radius)
        return float(np.hypot(0.5 * dims[0], dims[1]))
    if geometry == pb.GEOM_CAPSULE:
        return 0.5 * float(dims[0]) + float(dims[1])
    return float("inf")  # meshes, planes: always drawn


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
        self._bounds: _Bounds | None = None
        self._static: tuple[tuple, list[_Shape], int] = ((), [], 0)
        """The static bodies' visual data and poses as last read, their shapes, and a version
        number that changes with them (the backgrounds' key)."""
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
        static_shapes, version = self._static_scene(static)
        bg = self._background(cam, lt, box is None, version, moving, (u0, v0, w, h))
        crop = np.s_[v0:v0 + h, u0:u0 + w]
        links, poses, seen = self._moving_in_view(moving, cam, (u0, v0, w, h))
        if box is None:  # full frames draw every moving link: culling them changed an arm pixel by 1 in a
            seen = [True] * len(seen)  # sequence (datagen render-seq --seed 2), not understood yet
        if any(seen):
            rgb, seg, depth_m = self._draw_moving(cam, lt, (w, h), proj, static_shapes, links, poses, seen)
            front = (seg >= 0) & (depth_m < bg.depth_m[crop])
            rgb = np.where(front[..., None], rgb, bg.rgb[crop])
            seg = np.where(front, seg, bg.seg[crop])
            depth_m = np.where(front, depth_m, bg.depth_m[crop])
        else:  # nothing moving reaches the window: the background is the frame
            rgb, seg, depth_m = bg.rgb[crop].copy(), bg.seg[crop].copy(), bg.depth_m[crop].copy()
        lut = world.class_lut()
        mask = lut[np.clip(seg, -1, len(lut) - 2) + 1]
        return Frame(rgb=rgb, mask=mask, depth_m=depth_m, K=K, T_cam_world=cam.T_cam_world)

    def _draw_moving(self, cam: CameraConfig, light: LightConfig, size: tuple[int, int], proj: np.ndarray,
                     static_shapes: list[_Shape], links: list[list[_Shape]], poses: list[tuple],
                     seen: list[bool]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """TinyRenderer's buffers of the moving links in ``seen`` alone (``render_raw``'s layout):
        the world itself, every other shape hidden for the call. ``poses``: each link's world
        pose (position, quaternion xyzw) as PyBullet gives it."""
        culled = [e for link, keep in zip(links, seen, strict=True) if not keep for e in link]
        with self._hidden(static_shapes + culled):
            return render_raw(self.world, cam, light, size[0], size[1], proj)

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
            self._bounds = None
        return self._split[1], self._split[2]

    def _moving_in_view(self, moving: Sequence[int], cam: CameraConfig,
                        box: tuple[int, int, int, int]) -> tuple[list[list[_Shape]], list[tuple], list[bool]]:
        """The moving links' shapes (with their colours now), their world poses and which may reach ``box``."""
        links, data = self._links(moving)
        if self._bounds is None:
            self._bounds = self._bound(data)
        bounds, cid = self._bounds, self._cid
        states = [pb.getBasePositionAndOrientation(body, physicsClientId=cid) if link < 0 else
                  pb.getLinkState(body, link, computeForwardKinematics=1, physicsClientId=cid)
                  for body, body_links in bounds.links
                  for link in body_links]
        # a base's pose is its centre of mass's; getLinkState gives the mass centre first, the link frame at 4
        centre = np.array([s[0] for s in states])
        seen = spheres_in_window(centre, bounds.radius_m, cam.K, cam.T_cam_world, box, cam.near)
        return links, [s if len(s) == 2 else s[4:6] for s in states], seen.tolist()

    def _bound(self, data: tuple) -> _Bounds:
        """One bounding sphere per moving link about its centre of mass, from its shapes' visual
        data (frames relative to the link's)."""
        links: list[tuple[int, tuple[int, ...]]] = []
        radius = []
        for body_data in data:
            by_link: dict[int, list] = {}
            for s in body_data:
                by_link.setdefault(s[1], []).append(s)
            if by_link:
                links.append((body_data[0][0], tuple(by_link)))
            for link, shapes in by_link.items():
                com = np.array(pb.getDynamicsInfo(shapes[0][0], link, physicsClientId=self._cid)[3])
                c = np.array([s[5] for s in shapes], float)
                r = np.array([_bounding_radius(s[2], s[3]) for s in shapes])
                radius.append(float(np.max(np.linalg.norm(c - com, axis=1) + r)))
        return _Bounds(tuple(links), np.array(radius))

    def _links(self, bodies: Sequence[int]) -> tuple[list[list[_Shape]], tuple]:
        """Per link of ``bodies`` with visual shapes (in their order), what recolours it: one entry
        (shape index -1: all its shapes) where its shapes share one colour, else one per shape; and
        the bodies' visual data (geometry, frame, colour)."""
        cid, flags = self._cid, pb.VISUAL_SHAPE_DATA_TEXTURE_UNIQUE_IDS
        data = tuple(pb.getVisualShapeData(b, flags=flags, physicsClientId=cid) for b in bodies)
        links: list[list[_Shape]] = []
        for body_data in data:
            by_link: dict[int, list[tuple[float, ...]]] = {}
            for s in body_data:
                by_link.setdefault(s[1], []).append(tuple(s[7]))
            for link, rgbas in by_link.items():
                body = body_data[0][0]
                links.append([(body, link, -1, rgbas[0])] if rgbas.count(rgbas[0]) == len(rgbas)
                             else [(body, link, i, rgba) for i, rgba in enumerate(rgbas)])
        return links, data

    def _static_scene(self, static: Sequence[int]) -> tuple[list[_Shape], int]:
        """The static shapes and the version of the static scene (their looks, every static body's pose).

        The raw visual data and poses are compared with the last call's (one tuple comparison);
        the shapes are worked out again only when they changed.
        """
        cid, flags = self._cid, pb.VISUAL_SHAPE_DATA_TEXTURE_UNIQUE_IDS
        signature = (tuple(pb.getVisualShapeData(b, flags=flags, physicsClientId=cid) for b in static),
                     tuple(pb.getBasePositionAndOrientation(b, physicsClientId=cid) for b in static))
        if signature != self._static[0]:
            self._static = (signature, [e for link in self._links(static)[0] for e in link], self._static[2] + 1)
        return self._static[1], self._static[2]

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
    def _background(self, cam: CameraConfig, light: LightConfig, full: bool, version: int,
                    moving: Sequence[int], box: tuple[int, int, int, int]) -> _Background:
        """The background of this scene with the tiles under ``box`` drawn (all of it for ``full``)."""
        key = (cam, light, full, version)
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
        with self._hidden([e for link in self._links(moving)[0] for e in link]):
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
