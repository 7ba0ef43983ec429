"""Render the top-down camera: RGB, class-id mask and metric depth.

The view and projection matrices come from :class:`kinematics.CameraConfig`,
so the ``K`` and ``T_cam_world`` stored beside every frame describe exactly
the renderer's geometry.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from kinematics import CameraConfig, projection_matrix_from_intrinsics, window_intrinsics
from sim._quiet import quiet_c_output
from sim.world import World

with quiet_c_output():  # pybullet prints its build time (to fd 2) when first imported
    import pybullet as pb

__all__ = ["Frame", "LightConfig", "render", "render_window"]


@dataclass(frozen=True)
class LightConfig:
    """TinyRenderer's single directional light."""

    direction: tuple[float, float, float] = (0.3, 0.4, 1.0)
    """Direction towards the light, world."""
    color: tuple[float, float, float] = (1.0, 1.0, 1.0)
    """Light colour, RGB in [0, 1]."""
    distance: float = 2.0
    """Light distance, metres (affects shadows)."""
    ambient: float = 0.6
    """Ambient coefficient."""
    diffuse: float = 0.35
    """Diffuse coefficient."""
    specular: float = 0.05
    """Specular coefficient."""
    shadow: bool = False
    """Cast shadows."""


@dataclass(frozen=True)
class Frame:
    """One rendered view.

    Attributes:
        rgb: ``(H, W, 3)`` uint8.
        mask: ``(H, W)`` uint8 class ids (see :data:`sim.classes.CLASS_NAMES`).
        depth_m: ``(H, W)`` float32 depth along the optical axis, metres.
        K: ``(3, 3)`` OpenCV intrinsics.
        T_cam_world: ``(4, 4)`` OpenCV extrinsics, world -> camera.
    """

    rgb: np.ndarray
    mask: np.ndarray
    depth_m: np.ndarray
    K: np.ndarray
    T_cam_world: np.ndarray


def render(world: World, camera: CameraConfig | None = None, light: LightConfig | None = None) -> Frame:
    """Render ``world`` through ``camera`` (default: the scene's camera) with TinyRenderer.

    Args:
        world: the world to look at.
        camera: pose, FOV and size; defaults to ``world.scene.camera``.
        light: lighting; defaults to :class:`LightConfig`.

    Returns:
        A :class:`Frame` whose ``K`` and ``T_cam_world`` match the image.
    """
    cam = camera if camera is not None else world.scene.camera
    return _render(world, cam, light, cam.width, cam.height, cam.projection_matrix, cam.K)


def render_window(world: World, camera: CameraConfig | None, light: LightConfig | None,
                  box: tuple[int, int, int, int]) -> Frame:
    """Render only the window ``box = (u0, v0, w, h)`` of ``camera``'s full frame.

    The same pose, with an off-centre frustum (:func:`kinematics.projection_matrix_from_intrinsics`
    of :func:`kinematics.window_intrinsics`), so that the window's pixels are the full
    frame's pixels ``[v0:v0+h, u0:u0+w]``: the same focal length, the principal point
    moved to ``(cx - u0, cy - v0)``. TinyRenderer fills only the window's pixels, so it costs
    a fraction of a full frame (``tests/sim/test_window_render.py`` pins the equality).

    The box must lie inside the full frame (a real sensor's region of interest does):
    :func:`kinematics.clamp_window` gives the fixed-size box nearest to centred on a pixel.

    Args:
        world: the world to look at.
        camera: the full frame's camera; defaults to ``world.scene.camera``.
        light: lighting; defaults to :class:`LightConfig`.
        box: ``(u0, v0, w, h)`` in the full frame's pixel grid: top-left pixel and size.

    Returns:
        A ``h x w`` :class:`Frame` whose ``K`` is the window's and ``T_cam_world`` the camera's.

    Raises:
        ValueError: the box is empty or not inside the full frame.
    """
    cam = camera if camera is not None else world.scene.camera
    K, proj = window_projection(cam, box)
    return _render(world, cam, light, int(box[2]), int(box[3]), proj, K)


def window_projection(cam: CameraConfig, box: tuple[int, int, int, int]) -> tuple[np.ndarray, np.ndarray]:
    """The window ``box = (u0, v0, w, h)``'s ``K`` (3, 3) and OpenGL projection matrix (4, 4).

    Raises:
        ValueError: the box is empty or not inside ``cam``'s full frame.
    """
    u0, v0, w, h = (int(b) for b in box)
    if not (w > 0 and h > 0 and u0 >= 0 and v0 >= 0 and u0 + w <= cam.width and v0 + h <= cam.height):
        raise ValueError(f"window {tuple(box)} (u0, v0, w, h) is not inside the {cam.width}x{cam.height} "
                         "frame: use kinematics.clamp_window to place it")
    K = window_intrinsics(cam.K, (u0, v0, w, h))
    return K, projection_matrix_from_intrinsics(K, w, h, cam.near, cam.far, cam.principal_offset_px)


def _render(world: World, cam: CameraConfig, light: LightConfig | None, width: int, height: int,
            projection_matrix: np.ndarray, K: np.ndarray) -> Frame:
    """TinyRenderer through ``cam``'s pose with the given projection matrix and image size."""
    rgb, seg, depth_m = render_raw(world, cam, light, width, height, projection_matrix)
    lut = world.class_lut()
    mask = lut[np.clip(seg, -1, len(lut) - 2) + 1]
    return Frame(rgb=rgb, mask=mask, depth_m=depth_m, K=K, T_cam_world=cam.T_cam_world)


def render_raw(world: World, cam: CameraConfig, light: LightConfig | None, width: int, height: int,
               projection_matrix: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """TinyRenderer's buffers: RGB ``(h, w, 3)`` uint8, body ids ``(h, w)`` int64 (-1: none) and
    depth along the optical axis ``(h, w)`` float32, metres."""
    lt = light if light is not None else LightConfig()
    w, h, rgba, depth, seg = world.client.getCameraImage(
        width,
        height,
        viewMatrix=cam.view_matrix.tolist(),
        projectionMatrix=np.asarray(projection_matrix, dtype=float).tolist(),
        lightDirection=list(lt.direction),
        lightColor=list(lt.color),
        lightDistance=lt.distance,
        shadow=int(lt.shadow),
        lightAmbientCoeff=lt.ambient,
        lightDiffuseCoeff=lt.diffuse,
        lightSpecularCoeff=lt.specular,
        renderer=pb.ER_TINY_RENDERER,
    )
    rgb = np.asarray(rgba, dtype=np.uint8).reshape(h, w, 4)[..., :3].copy()
    # Without ER_SEGMENTATION_MASK_OBJECT_AND_LINKINDEX the buffer holds body ids (-1: none).
    seg = np.asarray(seg, dtype=np.int64).reshape(h, w)
    depth_m = cam.depth_from_buffer(np.asarray(depth).reshape(h, w)).astype(np.float32)
    return rgb, seg, depth_m
