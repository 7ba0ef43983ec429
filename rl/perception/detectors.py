"""A detector, named so that any process can rebuild it, and the one function that loads it.

A :class:`DetectorSpec` names a checkpoint folder, ``"colour"`` for the stand-in, or a
:class:`~vision.types.DetectorProtocol` object (which must then pickle), with the metadata
:func:`rl.spec.resolve_spec` read from it. :func:`load_detector` turns it into a detector;
torch is imported only for a checkpoint.
"""

from __future__ import annotations

import logging
import os
from dataclasses import dataclass, field, replace
from pathlib import Path

from armstrike import UserError
from rl.perception.colour_detector import COLOUR, ColourDetector
from sim import SceneConfig
from vision.runtime import candidates
from vision.types import DetectorProtocol

__all__ = ["DetectorSpec", "load_detector", "load_native_detector", "pick_backend", "resolve_backends"]

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class DetectorSpec:
    """A detector, as any process can rebuild it.

    Attributes:
        detector: a vision checkpoint folder (or run folder; :func:`rl.spec.resolve_spec`
            opens it, a :class:`~vision.checkpoint.Checkpoint`), ``"colour"`` (the stand-in,
            :class:`~rl.perception.colour_detector.ColourDetector`), or a detector object
            (it must pickle for the pool and subproc vector envs).
        backend: the checkpoint's network runtime (:data:`vision.runtime.RUNTIMES`), or
            "auto": measured once where the spec is resolved (:func:`resolve_backends`), or
            where the process loads it (:func:`pick_backend`) when nothing resolved it.
        window: a lighter checkpoint that segments the tracker's windows, or None.
        device: torch device of the checkpoint ("auto" picks).
        native: a checkpoint trained at the sensor's native resolution, for the reads of
            :mod:`rl.perception.native` (``PerceptionConfig.native_detector``), or None.
        tracker_noise: the tracker's noise fitted to the checkpoint (its ``tracker.json``),
            laid over the tracker's config in tracker mode; None: the defaults.
    """

    detector: str | Path | DetectorProtocol
    backend: str = "auto"
    window: str | Path | None = None
    device: str = "auto"
    native: str | Path | None = None
    native_backend: str = "auto"
    """The native checkpoint's runtime, like ``backend``."""
    tracker_noise: dict[str, float] | None = field(default=None, compare=False)

    @property
    def is_colour(self) -> bool:
        """Whether it names the colour stand-in."""
        return isinstance(self.detector, str | os.PathLike) and str(self.detector) == COLOUR

    @property
    def is_checkpoint(self) -> bool:
        """Whether it names a checkpoint folder (a path, or a :class:`vision.checkpoint.Checkpoint`
        :func:`rl.spec.resolve_spec` opened)."""
        return isinstance(self.detector, str | os.PathLike) and not self.is_colour

    def __str__(self) -> str:
        return str(self.detector) if isinstance(self.detector, str | os.PathLike) else type(self.detector).__name__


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
    if not isinstance(spec.detector, str | os.PathLike):
        return spec.detector
    if spec.is_colour:
        scene = scene if scene is not None else SceneConfig()
        cam = replace(scene.camera, width=image_size_px, height=image_size_px)
        log.info("detector: the built-in colour-threshold stand-in (not the ResNet18-UNet)")
        return ColourDetector(cam.K, cam.T_cam_world, scene.ball_start_xyz[2], scene.bucket.rim_z,
                              post_top_z_m=scene.post_top_z)
    from vision import Detector  # torch

    backend = pick_backend(spec.backend, spec.device, spec.window if spec.window is not None else spec.detector)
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
    return load_detector(replace(spec, detector=spec.native, window=None, native=None, backend=spec.native_backend),
                         scene, image_size_px)


def pick_backend(backend: str, device: str = "auto", checkpoint: str | Path | None = None,
                 input_hw: tuple[int, int] | None = None, batch: int = 8) -> str:
    """The network runtime to load a checkpoint with: ``backend`` itself unless it is
    ``"auto"``, which measures the runtimes on this CPU (:func:`vision.autotune.pick_runtime`,
    cached by CPU model and weights hash) on ``batch`` inputs of ``input_hw`` (None: full
    frames), one thread, and logs what it picked and why."""
    if backend != "auto":
        return backend
    if checkpoint is None:
        raise ValueError("backend auto needs the checkpoint to measure")
    from vision.autotune import pick_runtime  # torch

    pick = pick_runtime(checkpoint, input_hw, batch, threads=1, device=device)
    log.info("%s", pick.reason)
    return pick.runtime


def resolve_backends(spec: DetectorSpec, source: str, window_px: int, sensor_px: int = 0,
                     native_window_px: int = 64, batch: int = 8) -> DetectorSpec:
    """``spec`` with each ``"auto"`` runtime measured and named, for what each network runs most:

    - the detector: the tracker's windows of ``window_px`` (by its window network, if it has
      one, whose runtime it shares) in tracker mode without a native sensor, else full frames;
    - the native checkpoint (``sensor_px``): the tracker's windows of ``native_window_px`` in
      tracker mode, else the ball's and bucket's reads (timed as 64 px windows).

    ``spec``'s checkpoints are opened (:func:`rl.spec.resolve_spec`). A stand-in or an object
    detector is returned as it is."""
    if not spec.is_checkpoint:
        return spec
    windowed = source == "tracker" and window_px > 0
    out = spec
    if spec.backend == "auto":
        net = spec.window if spec.window is not None else spec.detector
        hw = (window_px, window_px) if windowed and not sensor_px else None
        backend = pick_backend("auto", spec.device, net, hw, batch)
        if spec.window is not None and backend != "torch":  # the window network's runtime serves both
            checkpoint = spec.detector  # opened by rl.spec.resolve_spec
            if backend not in candidates(checkpoint.folder, checkpoint.weights_sha256)[0]:  # type: ignore[union-attr]
                log.info("runtime auto: %s lacks %s: torch for both", spec.detector, backend)
                backend = "torch"
        out = replace(out, backend=backend)
    if spec.native is not None and spec.native_backend == "auto":
        px = native_window_px if windowed else 64
        out = replace(out, native_backend=pick_backend("auto", spec.device, spec.native, (px, px), batch))
    return out
