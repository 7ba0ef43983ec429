"""A detector, named so that any process can rebuild it, and the one function that loads it.

A :class:`DetectorSpec` names a checkpoint folder, ``"colour"`` for the stand-in, or a
:class:`~vision.types.DetectorProtocol` object (which must then pickle), with the metadata
:func:`rl.spec.resolve_spec` read from it. :func:`load_detector` turns it into a detector;
torch is imported only for a checkpoint.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field, replace
from pathlib import Path

from armstrike import UserError
from rl.perception.colour_detector import COLOUR, ColourDetector
from sim import SceneConfig
from vision.types import DetectorProtocol

__all__ = ["DetectorSpec", "load_detector", "load_native_detector", "pick_backend"]

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class DetectorSpec:
    """A detector, as any process can rebuild it.

    Attributes:
        detector: a vision checkpoint folder (or run folder), ``"colour"`` (the stand-in,
            :class:`~rl.perception.colour_detector.ColourDetector`), or a detector object
            (it must pickle for the pool and subproc vector envs).
        backend: the checkpoint's network runtime, "torch", "onnxruntime", or "auto"
            (:func:`pick_backend`: where the process loads it).
        window: a lighter checkpoint that segments the tracker's windows, or None.
        device: torch device of the checkpoint ("auto" picks).
        native: a checkpoint trained at the sensor's native resolution, for the reads of
            :mod:`rl.perception.native` (``EnvConfig.native_detector``), or None.
        tracker_noise: the tracker's noise fitted to the checkpoint (its ``tracker.json``),
            laid over the tracker's config in tracker mode; None: the defaults.
    """

    detector: str | Path | DetectorProtocol
    backend: str = "auto"
    window: str | Path | None = None
    device: str = "auto"
    native: str | Path | None = None
    tracker_noise: dict[str, float] | None = field(default=None, compare=False)

    @property
    def is_colour(self) -> bool:
        """Whether it names the colour stand-in."""
        return isinstance(self.detector, str | Path) and str(self.detector) == COLOUR

    @property
    def is_checkpoint(self) -> bool:
        """Whether it names a checkpoint folder."""
        return isinstance(self.detector, str | Path) and not self.is_colour

    def __str__(self) -> str:
        return str(self.detector) if isinstance(self.detector, str | Path) else type(self.detector).__name__


def load_detector(spec: DetectorSpec, scene: SceneConfig | None = None, image_size_px: int = 128
                  ) -> DetectorProtocol:
    """The detector ``spec`` names: the object itself, the colour stand-in for ``scene``'s
    camera and planes, or the checkpoint (``vision.Detector.load``).

    Args:
        spec: the detector.
        scene: the world (the stand-in's default camera, ball plane and rim plane).
        image_size_px: frame size (the stand-in's default camera).

    Raises:
        UserError: the checkpoint cannot be read.
    """
    if not isinstance(spec.detector, str | Path):
        return spec.detector
    if spec.is_colour:
        scene = scene if scene is not None else SceneConfig()
        cam = replace(scene.camera, width=image_size_px, height=image_size_px)
        log.info("detector: the built-in colour-threshold stand-in (not the ResNet18-UNet)")
        return ColourDetector(cam.K, cam.T_cam_world, scene.ball_start_xyz[2], scene.bucket.rim_z,
                              post_top_z_m=scene.post_top_z)
    from vision import Detector  # torch

    backend = pick_backend(spec.backend, spec.device)
    try:
        return Detector.load(spec.detector, device=spec.device, backend=backend, window=spec.window)
    except (OSError, ValueError, KeyError, RuntimeError) as exc:
        raise UserError(f"cannot load detector checkpoint {spec.detector}: {exc}") from exc


def load_native_detector(spec: DetectorSpec, scene: SceneConfig | None = None, image_size_px: int = 128
                         ) -> DetectorProtocol:
    """The detector of the native reads: ``spec.native``'s checkpoint, or the colour stand-in
    (which reads any scale) when it is the detector.

    Raises:
        UserError: a checkpoint detector without a native one, or one that cannot be read.
    """
    if spec.native is None:
        if spec.is_colour:
            return load_detector(spec, scene, image_size_px)
        raise UserError("sensor_px needs native_detector= (--native-detector): a checkpoint trained at the "
                        "sensor's resolution (python -m datagen render --resolution 512, then vision train)")
    return load_detector(replace(spec, detector=spec.native, window=None, native=None), scene, image_size_px)


def pick_backend(backend: str, device: str = "auto") -> str:
    """The network runtime to load a checkpoint with: ``backend`` itself unless it is
    ``"auto"``, which picks torch on CUDA and where the CPU runs bf16 natively (AVX512-BF16 or
    AMX: torch's bf16 is the fastest there), and ONNX Runtime (fp32) on other CPUs, where it ran
    faster than torch's fp32 in the loop (``python -m rl bench --backends torch onnxruntime``)."""
    if backend != "auto":
        return backend
    from vision.model import bf16_supported, pick_device  # torch

    dev = pick_device(device)
    chosen = "torch" if dev.type != "cpu" or bf16_supported(dev) else "onnxruntime"
    log.info("detector backend auto: %s (%s)", chosen, "CUDA" if dev.type != "cpu" else
             "bf16 native on this CPU" if chosen == "torch" else "no native bf16 on this CPU")
    return chosen
