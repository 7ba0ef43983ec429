"""The frozen Detector: RGB frames -> ball and bucket centres, pixels and world (what rl uses).

Loaded from a self-describing checkpoint (``detector.json`` + ``model.safetensors``);
runs in eval and inference mode, bf16 autocast and channels_last where the
device supports them, batched. A missing or partly hidden ball gives
``ball_found=False`` or a flagged (``ball_partial``) estimate; it never raises.
"""

from __future__ import annotations

import json
import logging
import warnings
from pathlib import Path
from typing import Any

import numpy as np
import torch

from armstrike import UserError
from vision.checkpoint import (
    CONFIG_NAME,
    Checkpoint,
    check_detector_config,
    load_model_state,
)
from vision.data import check_class_names
from vision.frame_geometry import BALL, FrameAnalysis, analyse_frame
from vision.model import autocast, bf16_supported, build_model, pick_device, to_input
from vision.onnx_backend import load_onnx
from vision.onnx_int8 import load_onnx_int8
from vision.openvino_backend import load_openvino
from vision.runtime import RUNTIMES
from vision.tracking.noise import read_tracker_noise
from vision.types import Detection

__all__ = ["WINDOW_MULTIPLE_PX", "Detector", "FrameAnalysis", "analyse_frame"]

log = logging.getLogger(__name__)
WINDOW_MULTIPLE_PX = 32
"""The UNet's input sides must be multiples of this (five stride-2 stages)."""


class Detector:
    """ResNet18-UNet segmentation + geometry, frozen. Implements :class:`vision.types.DetectorProtocol`.

    Use :meth:`load`; ``detect`` / ``detect_batch`` take uint8 RGB frames.
    """

    def __init__(self, model: torch.nn.Module, config: dict[str, Any], device: torch.device,
                 bf16: bool, freeze: bool = True, network: Any = None, backend: str = "torch") -> None:
        self.model = model
        self.freeze = freeze
        self._frozen: dict[tuple[bool, int, int], Any] = {}
        self.network = network
        """The network under another runtime than torch (:mod:`vision.onnx_backend`,
        :mod:`vision.openvino_backend`), or None: torch's."""
        self.window_network: Detector | None = None  # segments windows instead (use_for_windows)
        self.tracker_noise: dict[str, float] | None = None
        """The tracker's measurement noise fitted to this network (the checkpoint's
        ``tracker.json``, ``python -m vision fit-tracker``), or None: the true masks' defaults."""
        self.weights_sha256: str | None = None
        """The hex SHA-256 of the weights file :meth:`load` read (checked against the checkpoint's
        ``detector.json``), which every other runtime's network is tied to; None: not loaded from a file."""
        self.backend = backend if network is not None else "torch"
        """The network's runtime, one of :data:`vision.runtime.RUNTIMES`."""
        self.config = config
        self.device = device
        self.bf16 = bf16
        cam = config["camera"]
        self.K = np.asarray(cam["K"], float)
        self.T_cam_world = np.asarray(cam["T_cam_world"], float)
        self.frame_size = (int(cam["width"]), int(cam["height"]))
        self.input_size = tuple(int(s) for s in config["input_size"])
        norm = config["normalisation"]
        self._mean, self._std = tuple(norm["mean"]), tuple(norm["std"])
        self.class_names: tuple[str, ...] = tuple(
            c["name"] for c in sorted(config.get("classes", []), key=lambda c: c["id"]))
        """The network's classes by id: :data:`vision.data.CLASS_NAMES`, or its first five (a
        network trained on a world without obstacle posts)."""

    @classmethod
    def load(cls, path: str | Path | Checkpoint, device: str = "auto", bf16: bool | None = None,
             threads: int | None = None, freeze: bool = True, backend: str = "torch",
             window: str | Path | None = None, tracker_noise: bool = True) -> Detector:
        """Load a checkpoint folder (or a run folder: its ``best/``).

        Args:
            path: checkpoint or run folder, or a :class:`~vision.checkpoint.Checkpoint` opened already.
            device: ``"auto"`` (CUDA if present, else CPU), ``"cpu"`` or ``"cuda"``.
            bf16: bf16 autocast; None: where the device supports it.
            threads: if given, ``torch.set_num_threads(threads)`` (process-wide). Use 1 when
                other processes share the cores: two threads on a busy 2-core machine ran
                20x slower than one here.
            freeze: on the CPU, trace the network once and freeze it (batch norm folded into
                the convolutions): about 40 % faster here; labels differ from the eager
                network's on well under 0.1 % of pixels (bf16 rounding).
            backend: the network's runtime (:data:`vision.runtime.RUNTIMES`): ``"torch"``;
                ``"onnxruntime"`` or ``"openvino"``, the network exported to the folder's
                ``model.onnx`` (exported on first use) and run on the CPU in fp32
                (:mod:`vision.onnx_backend`, :mod:`vision.openvino_backend`); or
                ``"openvino-int8"`` or ``"onnxruntime-int8"``, the int8 networks ``python -m
                vision quantize`` wrote into the folder (:mod:`vision.onnx_int8`). The rest of
                the pipeline is the same.
            window: another checkpoint that segments the windows (:meth:`use_for_windows`),
                loaded with the same device, bf16, freeze and backend; None: this one.
            tracker_noise: read the folder's ``tracker.json`` (:attr:`tracker_noise`); False
                for ``fit-tracker``, which writes it.

        Raises:
            UserError: the checkpoint is missing, unreadable, or not an armstrike detector of
                :data:`vision.data.CLASS_NAMES` (or its first five).
        """
        if threads is not None:
            torch.set_num_threads(max(1, int(threads)))
        dev = pick_device(device)
        use_bf16 = bf16_supported(dev) if bf16 is None else bool(bf16)
        det = cls._load_one(path, dev, use_bf16, threads, freeze, backend, tracker_noise)
        if window is not None:  # the windows' network: the same device, bf16, freeze and backend
            det.use_for_windows(cls._load_one(window, dev, use_bf16, None, freeze, backend, False))
        return det

    @classmethod
    def _load_one(cls, path: str | Path | Checkpoint, dev: torch.device, use_bf16: bool, threads: int | None,
                  freeze: bool, backend: str, tracker_noise: bool) -> Detector:
        """One checkpoint's detector (:meth:`load`'s, its device and bf16 picked)."""
        checkpoint = Checkpoint.open(path)
        folder, config = checkpoint.folder, checkpoint.config
        check_detector_config(config, folder / CONFIG_NAME)  # every figure the geometry reads, in range
        names = check_class_names(tuple(c["name"] for c in sorted(config.get("classes", []), key=lambda c: c["id"])),
                                  folder / CONFIG_NAME, "train it again with python -m vision train")
        widths = config.get("decoder_channels")
        model = build_model(config.get("arch", "unet"), config.get("encoder", "resnet18"), len(names),
                            int(config.get("encoder_depth", 5)), tuple(widths) if widths is not None else None)
        digest = load_model_state(folder, model)  # the bytes loaded, checked against detector.json's hash
        model = model.to(dev).eval().to(memory_format=torch.channels_last)
        for p in model.parameters():
            p.requires_grad_(False)
        if backend == "torch":
            det = cls(model, config, dev, use_bf16, freeze)
        elif backend in RUNTIMES:
            size = tuple(int(s) for s in config["input_size"])
            if backend == "onnxruntime":
                net = load_onnx(folder, model.cpu(), size, digest, threads)  # type: ignore[arg-type]
            elif backend == "onnxruntime-int8":
                net = load_onnx_int8(folder, digest, threads)
            else:
                net = load_openvino(folder, model.cpu(), size, digest, threads,  # type: ignore[arg-type]
                                    backend == "openvino-int8")
            det = cls(model, config, torch.device("cpu"), False, freeze, net, backend)
        else:
            raise UserError(f"unknown detector backend {backend!r}: use one of {', '.join(RUNTIMES)}")
        det.tracker_noise = read_tracker_noise(folder) if tracker_noise else None
        det.weights_sha256 = digest
        return det

    def use_for_windows(self, other: Detector) -> Detector:
        """Segment windows (:meth:`segment_windows`, the tracker's fast path) with ``other``'s
        network; the geometry stays this detector's. ``other`` is a lighter network trained
        on the same frames at window size (``python -m vision train --encoder-depth 3 --crop
        32``): at 32 px the full ResNet18-UNet costs about what it costs on a whole frame,
        its deepest stages working on 1-2 px maps. Returns ``self``.

        Raises:
            UserError: ``other`` sees another pixel scale (frame or input size).
        """
        if (other.frame_size, other.input_size) != (self.frame_size, self.input_size):
            raise UserError(f"window network: frame {other.frame_size} px, input {other.input_size} px; "
                            f"the detector's are {self.frame_size} and {self.input_size}: train it on the "
                            "same frames")
        self.window_network = other
        return self

    @property
    def randomization(self) -> dict[str, Any] | None:
        """The look randomisation of the training set, as its checkpoint recorded it.

        ``{"preset": NAME, "config": {...RandomizationConfig fields...}}`` (a copy; plain
        JSON, since vision never imports sim: ``sim.randomization.randomization_from_dict``
        turns ``["config"]`` back into a config), or None for a checkpoint written before
        checkpoints recorded it.
        """
        value = self.config.get("randomization")
        return None if value is None else json.loads(json.dumps(value))

    def _network(self, x: torch.Tensor) -> Any:
        """The network to run: another runtime's, or traced and frozen on the CPU (once per bf16
        setting and input height and width: a trace is specialised to its shape), else eager."""
        if self.network is not None:
            return self.network
        if not self.freeze or self.device.type != "cpu":
            return self.model
        key = (self.bf16, int(x.shape[-2]), int(x.shape[-1]))
        if key not in self._frozen:
            try:
                with warnings.catch_warnings(), autocast(self.device, self.bf16):
                    warnings.simplefilter("ignore")
                    self._frozen[key] = torch.jit.freeze(torch.jit.trace(self.model, x))
            except Exception as exc:  # noqa: BLE001 - freezing is only an optimisation
                log.warning("could not trace and freeze the network (%s); running it eagerly", exc)
                self._frozen[key] = self.model
        return self._frozen[key]

    def segment(self, rgbs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Class ids ``(N, H, W)`` uint8 and the ball probability ``(N, H, W)`` float32.

        Full frames: resized to the network's input size and the logits back to ``(H, W)``.
        """
        return self._segment(self._check(rgbs), self.input_size[::-1])

    def segment_windows(self, rgbs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`segment` for windows ``(N, h, w, 3)`` uint8 cut from (or rendered as) parts of frames.

        The network sees them at the scale it was trained at: the full frame's pixels
        scaled by input size over frame size (1 for every level's detector here: the
        window's own pixels, no resize). It is fully convolutional but needs sides that are
        multiples of :data:`WINDOW_MULTIPLE_PX`: other sizes are padded (edge pixels
        repeated, at the bottom and right) and the padding cut off again. With a window
        network (:meth:`use_for_windows`) it is that network's.
        """
        if self.window_network is not None:
            return self.window_network.segment_windows(rgbs)
        rgbs = self._check(rgbs)
        h, w = rgbs.shape[1:3]
        (fw, fh), (iw, ih) = self.frame_size, self.input_size
        return self._segment(rgbs, (max(1, round(h * ih / fh)), max(1, round(w * iw / fw))),
                             WINDOW_MULTIPLE_PX)

    def _segment(self, rgbs: np.ndarray, net_hw: tuple[int, int], multiple: int = 1
                 ) -> tuple[np.ndarray, np.ndarray]:
        """The network on ``rgbs`` ``(N, H, W, 3)`` resized to ``net_hw`` and padded to ``multiple``."""
        nh, nw = (int(s) for s in net_hw)
        with torch.inference_mode():
            x = torch.from_numpy(rgbs).to(self.device)
            x = to_input(x, self._mean, self._std)
            h, w = x.shape[-2:]
            if (h, w) != (nh, nw):
                x = torch.nn.functional.interpolate(x, size=(nh, nw), mode="bilinear",
                                                    antialias=True, align_corners=False)
            pad_h, pad_w = -nh % multiple, -nw % multiple
            if pad_h or pad_w:
                x = torch.nn.functional.pad(x, (0, pad_w, 0, pad_h), mode="replicate")
            x = x.contiguous(memory_format=torch.channels_last)
            net = self._network(x)
            with autocast(self.device, self.bf16):
                logits = net(x)
            logits = logits.float()[..., :nh, :nw]
            if logits.shape[-2:] != (h, w):
                logits = torch.nn.functional.interpolate(logits, size=(h, w), mode="bilinear",
                                                         align_corners=False)
            labels = logits.argmax(1).to(torch.uint8)
            ball = torch.softmax(logits, 1)[:, BALL]
        return labels.cpu().numpy(), ball.cpu().numpy()

    def analyse_batch(self, rgbs: np.ndarray, K: np.ndarray | None = None,
                      T_cam_world: np.ndarray | None = None) -> list[FrameAnalysis]:
        """Like :meth:`detect_batch`, with every method's intermediate results.

        Raises:
            ValueError: ``K`` is None (the checkpoint's nominal camera) but the frames are not
                of its size (:attr:`frame_size`): that ``K`` would not describe them.
        """
        rgbs = self._check(rgbs)
        (fw, fh), (h, w) = self.frame_size, rgbs.shape[1:3]
        if K is None and (w, h) != (fw, fh):
            raise ValueError(f"frames of {w}x{h} px: this detector's camera sees {fw}x{fh} px frames; "
                             "render them at that size, or pass the frames' own K")
        labels, prob = self.segment(rgbs)
        n = len(labels)
        Ks = self._per_frame(K, self.K, (3, 3), n)
        Ts = self._per_frame(T_cam_world, self.T_cam_world, (4, 4), n)
        return [analyse_frame(labels[i], prob[i], Ks[i], Ts[i], self.config) for i in range(n)]

    def analyse_windows(self, rgbs: np.ndarray, K_windows: np.ndarray, T_cam_world: np.ndarray | None = None,
                        find_bucket: bool = False) -> list[FrameAnalysis]:
        """The ball in windows around it: the fast path of a locked tracker.

        Each window is a ``h x w`` part of a full frame (cut from it, or rendered alone by
        ``sim.render_window``); its camera is the frame's with the principal point moved
        by the window's origin (:func:`kinematics.window_intrinsics`). The network runs
        on the windows at native pixel scale (:meth:`segment_windows`), the geometry is
        :func:`analyse_frame`'s with the window's ``K``, so world positions are the
        full frame's and pixel positions (``ball_uv_px``, the estimates') the window's.

        The bucket is looked for only with ``find_bucket`` (a window around it, as
        ``rl.perception.native`` reads at the sensor's native resolution): it does not move,
        so find it on a full frame. Nor is the paper's Hough centre (``baselines=False``).

        Args:
            rgbs: ``(N, h, w, 3)`` uint8 windows, all of one size (32 or 64 px sides run
                unpadded; others are padded to multiples of 32).
            K_windows: ``(N, 3, 3)`` or ``(3, 3)`` the windows' intrinsics, pixels.
            T_cam_world: ``(N, 4, 4)`` or ``(4, 4)`` world -> camera; None: the
                checkpoint's nominal camera.

        Returns:
            One ball-only :class:`FrameAnalysis` per window.
        """
        labels, prob = self.segment_windows(rgbs)
        n = len(labels)
        Ks = self._per_frame(K_windows, self.K, (3, 3), n)
        Ts = self._per_frame(T_cam_world, self.T_cam_world, (4, 4), n)
        return [analyse_frame(labels[i], prob[i], Ks[i], Ts[i], self.config, find_bucket=find_bucket,
                              baselines=False) for i in range(n)]

    def detect_windows(self, rgbs: np.ndarray, K_windows: np.ndarray, T_cam_world: np.ndarray | None = None,
                       find_bucket: bool = False) -> list[Detection]:
        """:meth:`analyse_windows`' :class:`Detection` s (ball only unless ``find_bucket``)."""
        return [a.detection for a in self.analyse_windows(rgbs, K_windows, T_cam_world, find_bucket)]

    def detect_batch(self, rgbs: np.ndarray, K: np.ndarray | None = None,
                     T_cam_world: np.ndarray | None = None) -> list[Detection]:
        """Frames ``(N, H, W, 3)`` uint8 -> one :class:`Detection` each.

        ``K`` ``(3, 3)`` or ``(N, 3, 3)`` and ``T_cam_world`` ``(4, 4)`` or ``(N, 4, 4)``
        describe the frames' camera; None means the checkpoint's nominal camera, and then
        the frames must be of its size (:attr:`frame_size`; a ``ValueError`` if not).
        """
        return [a.detection for a in self.analyse_batch(rgbs, K, T_cam_world)]

    def detect(self, rgb: np.ndarray, K: np.ndarray | None = None,
               T_cam_world: np.ndarray | None = None) -> Detection:
        """One ``(H, W, 3)`` uint8 frame -> :class:`Detection`."""
        rgb = np.asarray(rgb)
        if rgb.ndim != 3:
            raise ValueError(f"detect expects one (H, W, 3) uint8 frame, got shape {rgb.shape}")
        return self.detect_batch(rgb[None], K, T_cam_world)[0]

    def _check(self, rgbs: np.ndarray) -> np.ndarray:
        rgbs = np.asarray(rgbs)
        if rgbs.ndim != 4 or rgbs.shape[-1] != 3 or rgbs.dtype != np.uint8:
            raise ValueError(f"expected (N, H, W, 3) uint8 RGB frames, got {rgbs.shape} {rgbs.dtype}")
        return np.ascontiguousarray(rgbs)

    @staticmethod
    def _per_frame(value: np.ndarray | None, default: np.ndarray, shape: tuple[int, int], n: int) -> np.ndarray:
        arr = np.asarray(default if value is None else value, float)
        if arr.shape == shape:
            return np.broadcast_to(arr, (n, *shape))
        if arr.shape != (n, *shape):
            raise ValueError(f"camera matrix of shape {arr.shape}: expected {shape} or {(n, *shape)}")
        return arr
