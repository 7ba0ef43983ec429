"""Render the top-down camera: RGB, class-id mask and metric depth.

The view and projection matrices come from :class:`kinematics.CameraConfig`,
so the ``K`` and ``T_cam_world`` stored beside every frame describe exactly
the renderer's geometry.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from kinematics import CameraConfig
from sim._quiet import quiet_c_output
from sim.world import World

with quiet_c_output():  # pybullet prints its build time (to fd 2) when first imported
    import pybullet as pb

__all__ = ["Frame", "LightConfig", "render"]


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
    lt = light if light is not None else LightConfig()
    w, h, rgba, depth, seg = world.client.getCameraImage(
        cam.width,
        cam.height,
        viewMatrix=cam.view_matrix.tolist(),
        projectionMatrix=cam.projection_matrix.tolist(),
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
    seg = np.asarray(seg, dtype=np.int64).reshape(h, w)
    lut = world.class_lut()
    # Without ER_SEGMENTATION_MASK_OBJECT_AND_LINKINDEX the buffer holds body ids (-1: none).
    mask = lut[np.clip(seg, -1, len(lut) - 2) + 1]
    depth_m = cam.depth_from_buffer(np.asarray(depth).reshape(h, w)).astype(np.float32)
    return Frame(rgb=rgb, mask=mask, depth_m=depth_m, K=cam.K, T_cam_world=cam.T_cam_world)
