"""Calibration from the scene (``PerceptionConfig.calibration="scene"``): each episode's camera from
the table's markers in the frame the sensor renders at reset anyway.

:class:`SceneCalibrator` joins a level's markers (their world positions, from
:attr:`sim.SceneConfig.marker_xyz_world`) to :func:`vision.calibration.calibrate`, given the
rig's nominal camera, never the episode's. :meth:`SceneCalibrator.refine` reads the markers
again from regions of interest at the sensor's native resolution, for the calibration
benchmark (``python -m rl calibration-benchmark``) to weigh against its cost.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import replace

import numpy as np

from armstrike import UserError
from kinematics import CameraConfig
from sim import SceneConfig
from vision.calibration import CalibrationConfig, CameraFit, calibrate, marker_boxes

__all__ = ["SceneCalibrator", "focal_at"]

Box = tuple[int, int, int, int]


def focal_at(fit: CameraFit, fit_px: int, camera: CameraConfig) -> np.ndarray:
    """The intrinsics ``(3, 3)`` of ``camera`` (the nominal one at the size perception reads) with
    the field of view of ``fit`` (made on a ``fit_px``-pixel image): the focal length scaled by
    the two sizes, the principal point the renderer's nominal one at ``camera``'s size."""
    K = camera.K.copy()
    K[0, 0] = K[1, 1] = fit.focal_px * camera.height / fit_px
    return K


class SceneCalibrator:
    """The camera of each episode, from the markers of a level's table.

    Args:
        scene: the world; it must have markers (the ``aim`` level's).
        config: how the markers are read and the camera fitted.

    Raises:
        UserError: the scene has no markers.
    """

    def __init__(self, scene: SceneConfig, config: CalibrationConfig | None = None) -> None:
        if scene.markers is None:
            raise UserError("calibration 'scene' needs calibration markers on the table (a level whose "
                            "SceneConfig has markers, e.g. aim): use calibration 'frame' or 'nominal' here")
        self.xyz_world = scene.marker_xyz_world
        self.radius_m = scene.markers.disc_radius_m
        self.config = config or CalibrationConfig()

    def __call__(self, rgb: np.ndarray, nominal: CameraConfig) -> CameraFit:
        """The camera of the full frame ``rgb`` ``(H, W, 3)``, given the rig's ``nominal`` camera at
        that size (its ``K`` and ``T_cam_world`` are the start and the prior)."""
        h, w = rgb.shape[:2]
        return calibrate([(rgb, (0, 0, w, h))], nominal.K, nominal.T_cam_world, self.xyz_world,
                         self.radius_m, self.config)

    def refine(self, fit: CameraFit, nominal: CameraConfig, px: int,
               read: Callable[[Box], np.ndarray]) -> CameraFit:
        """Read the markers again at the sensor's native resolution, each from a region of
        interest around it (``read(box)``: the window ``(u0, v0, w, h)`` of the ``px`` x ``px``
        sensor, ``(h, w, 3)``), placed by ``fit`` (the acquisition frame's calibration), and fit
        again there. Returns the fit in native pixels (``fit`` itself where it had fallen back)."""
        if not fit.calibrated:
            return fit
        native = replace(nominal, width=px, height=px)
        K_guess = native.K.copy()
        K_guess[0, 0] = K_guess[1, 1] = fit.focal_px * px / nominal.height
        tight = replace(self.config, search_radii=0.3)
        boxes = [b for b, used in zip(marker_boxes(K_guess, fit.T_cam_world, self.xyz_world, self.radius_m,
                                                   (px, px), tight), fit.used, strict=True) if used]
        windows = [(read(b), b) for b in boxes if b[2] > 0 and b[3] > 0]
        refined = calibrate(windows, native.K, native.T_cam_world, self.xyz_world, self.radius_m, tight,
                            guess=(K_guess, fit.T_cam_world))
        return refined if refined.calibrated else fit
