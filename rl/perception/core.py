"""Perception: one component that turns what an env sees into ball and bucket estimates.

An env hands a :class:`View` of each observation (the rendered frame with its camera,
and the simulator's truth) to a :class:`Perception`, which runs its source once over
a batch of views, keeps each env's last good estimate across misses
(:class:`LastEstimateFilter`) and writes the estimates into the observations through
the task's layout. The same object serves one env (the env itself), a chunk of envs
in one process (:class:`rl.vec.factory.PerceptionVecEnv`, for training and evaluation) and
evaluation's vector envs; the sources behind it:

- :class:`OracleSource`: the simulator's state (no frame needed);
- :class:`DetectorSource`: a :class:`~vision.types.DetectorProtocol` on the frames
  (the ResNet18-UNet ``vision.Detector``, or :class:`rl.perception.colour_detector.ColourDetector`);
  in tracker mode its detections go through a :class:`rl.perception.tracking.TrackerFilter` per env
  (the ball's 3-D position and velocity) instead of the last-estimate filter.

rl depends on vision only through :class:`vision.types.DetectorProtocol`; the real
``vision.Detector`` is imported lazily by :func:`load_detector`.
"""

from __future__ import annotations

import logging
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any, NamedTuple, Protocol

import numpy as np

from armstrike import UserError
from rl.perception.colour_detector import COLOUR, COLOUR_PRESET, ColourDetector
from rl.env.observation import ObservationLayout
from sim import SceneConfig
from sim.randomization import RandomizationConfig, load_randomization, randomization_from_dict
from vision.types import Detection, DetectorProtocol

__all__ = [
    "COLOUR",
    "COLOUR_PRESET",
    "ColourDetector",
    "DetectorSource",
    "Estimate",
    "Job",
    "LastEstimateFilter",
    "OracleSource",
    "Perception",
    "Source",
    "View",
    "frame_perception",
    "load_detector",
    "nominal_priors",
    "perception_for",
    "resolve_looks",
]

log = logging.getLogger(__name__)



@dataclass(frozen=True)
class View:
    """What an env saw for one observation.

    Attributes:
        ball_xyz: ``(3,)`` the simulator's ball centre, metres (the oracle's answer).
        bucket_xyz: ``(3,)`` the simulator's bucket centre at rim height, metres.
        rgb: ``(H, W, 3)`` uint8 top-down frame, or None where the source needs none.
        K: ``(3, 3)`` the frame's intrinsics (None without a frame).
        T_cam_world: ``(4, 4)`` the frame's extrinsics (None without a frame).
        window: ``(u0, v0, w, h)``: ``rgb`` is only this window of the full frame (the
            tracker's fast path) and ``K`` the window's (:func:`kinematics.window_intrinsics`);
            None: the full frame.
    """

    ball_xyz: np.ndarray
    bucket_xyz: np.ndarray
    rgb: np.ndarray | None = None
    K: np.ndarray | None = None
    T_cam_world: np.ndarray | None = None
    window: tuple[int, int, int, int] | None = None


@dataclass(frozen=True)
class Estimate:
    """What the observation uses, after the last-estimate fallback.

    Attributes:
        ball_xyz_world: ``(3,)`` ball centre estimate, metres.
        bucket_xyz_world: ``(3,)`` bucket centre (rim height) estimate, metres.
        ball_found: the source found the ball in this view (False: last estimate kept).
        bucket_found: the source found the bucket in this view.
        ball_velocity_xyz: ``(3,)`` the ball's velocity, m/s, where the source estimates it
            (the tracker); None: it does not (the observation's slot stays zero).
    """

    ball_xyz_world: np.ndarray
    bucket_xyz_world: np.ndarray
    ball_found: bool
    bucket_found: bool
    ball_velocity_xyz: np.ndarray | None = None


def nominal_priors(scene: SceneConfig) -> tuple[np.ndarray, np.ndarray]:
    """The estimates before any detection: the ball's nominal start and the bucket's nominal
    centre at rim height, ``(3,)`` each, metres, world."""
    k = scene.bucket
    return (np.asarray(scene.ball_start_xyz, dtype=float),
            np.array([k.centre_xyz[0], k.centre_xyz[1], k.rim_z]))


class LastEstimateFilter:
    """Keeps the last good ball and bucket estimates of one env across misses.

    Args:
        ball_prior_xyz: ``(3,)`` estimate used before the first detection (the nominal start).
        bucket_prior_xyz: ``(3,)`` likewise for the bucket.
    """

    def __init__(self, ball_prior_xyz: np.ndarray, bucket_prior_xyz: np.ndarray) -> None:
        self._prior = (np.asarray(ball_prior_xyz, float).copy(), np.asarray(bucket_prior_xyz, float).copy())
        self.reset()

    def reset(self) -> None:
        """Forget the estimates (a new episode): fall back to the priors."""
        self.ball_xyz, self.bucket_xyz = (p.copy() for p in self._prior)
        self.last = Estimate(self.ball_xyz.copy(), self.bucket_xyz.copy(), False, False)

    def skip(self) -> Estimate:
        """No detection this step: the last estimate."""
        return self.last

    def window_box(self) -> None:
        """The window to render next (detector mode: none, always the full frame)."""
        return None

    def update(self, det: Detection, view: View | None = None) -> Estimate:
        """Take a detection; a miss (or a non-finite position) keeps the last estimate."""
        ball_ok = bool(det.ball_found) and bool(np.all(np.isfinite(det.ball_xyz_world)))
        bucket_ok = bool(det.bucket_found) and bool(np.all(np.isfinite(det.bucket_xyz_world)))
        # Detections' arrays are never changed in place (sources make new ones), so the
        # filter and its estimates may share them.
        if ball_ok:
            self.ball_xyz = np.asarray(det.ball_xyz_world, dtype=float)
        if bucket_ok:
            self.bucket_xyz = np.asarray(det.bucket_xyz_world, dtype=float)
        self.last = Estimate(self.ball_xyz, self.bucket_xyz, ball_ok, bucket_ok)
        return self.last


class Source(Protocol):
    """A perception source: views in, one :class:`Detection` per view out, in one call."""

    needs_frame: bool
    """Whether the views must carry a rendered frame."""

    def estimate(self, views: Sequence[View]) -> list[Detection]:
        """One detection per view."""
        ...


_NAN2 = np.full(2, np.nan)
_NAN2.flags.writeable = False


class OracleSource:
    """The simulator's state: always found, exact."""

    needs_frame = False

    def estimate(self, views: Sequence[View]) -> list[Detection]:
        """The views' own truth as detections (no pixel centres: NaN)."""
        return [Detection(_NAN2, v.ball_xyz, True, _NAN2, v.bucket_xyz, True) for v in views]


class DetectorSource:
    """A detector on the rendered frames, one ``detect_batch`` per call.

    Args:
        detector: anything with ``detect_batch(rgbs, Ks, Ts)``.
    """

    needs_frame = True

    def __init__(self, detector: DetectorProtocol) -> None:
        self.detector = detector

    def estimate(self, views: Sequence[View]) -> list[Detection]:
        """Detect the views' frames, each with its own camera: the full frames in one batch,
        the windows (the tracker's fast path) in one batch per window size."""
        out: list[Detection | None] = [None] * len(views)
        groups: dict[tuple[bool, tuple[int, ...]], list[int]] = {}
        for k, v in enumerate(views):
            groups.setdefault((v.window is not None, v.rgb.shape), []).append(k)  # type: ignore[union-attr]
        for (windowed, _), idx in groups.items():
            rgbs = np.stack([views[k].rgb for k in idx])
            Ks = np.stack([views[k].K for k in idx])
            Ts = np.stack([views[k].T_cam_world for k in idx])
            detect = getattr(self.detector, "detect_windows", None) if windowed else None
            dets = (detect or self.detector.detect_batch)(rgbs, Ks, Ts)
            for k, d in zip(idx, dets, strict=True):
                out[k] = d
        return out  # type: ignore[return-value]


class Job(NamedTuple):
    """One observation for :meth:`Perception.apply` to fill."""

    row: int
    """Its row in the observations array."""
    env: int
    """Which env it belongs to (whose filter it uses)."""
    view: View | None
    """What the env saw (None: no detection this step, keep the last estimate)."""
    new_episode: bool = False
    """The first observation of an episode: the env's filter starts over first."""


class Perception:
    """A source and one :class:`LastEstimateFilter` per env; estimates written into observations.

    Args:
        source: where estimates come from.
        layout: the task's observation layout (where the ball and the bucket go).
        priors: ``(ball, bucket)`` ``(3,)`` estimates before the first detection.
        n_envs: envs served (their indices are 0..n_envs-1).
    """

    def __init__(self, source: Source, layout: ObservationLayout,
                 priors: tuple[np.ndarray, np.ndarray], n_envs: int = 1,
                 make_filter: Callable[[np.ndarray, np.ndarray], Any] | None = None) -> None:
        self.source, self.layout = source, layout
        make = make_filter or LastEstimateFilter
        self.filters = [make(*priors) for _ in range(n_envs)]

    def estimate(self, jobs: Sequence[Job]) -> list[Estimate]:
        """The estimate of each job, in order, from one source call over the jobs' views.

        A job without a view (no detection this step) keeps its env's last estimate. Jobs
        are taken in order, so one env may have two (its terminal observation, then the
        first of its next episode, with ``new_episode=True``).
        """
        seen = [k for k, job in enumerate(jobs) if job.view is not None]
        dets = dict(zip(seen, self.source.estimate([jobs[k].view for k in seen]), strict=True))  # type: ignore[misc]
        out = []
        for k, job in enumerate(jobs):
            filt = self.filters[job.env]
            if job.new_episode:
                filt.reset()
            out.append(filt.update(dets[k], job.view) if k in dets else filt.skip())
        return out

    def apply(self, obs: np.ndarray, jobs: Sequence[Job]) -> list[Estimate]:
        """:meth:`estimate`, and write each estimate into ``obs[job.row]`` (in place) through
        the layout; returns the estimates."""
        out = self.estimate(jobs)
        for job, est in zip(jobs, out, strict=True):
            obs[job.row] = self.layout.with_estimate(obs[job.row], est.ball_xyz_world, est.bucket_xyz_world,
                                                     est.ball_velocity_xyz)
        return out


def load_detector(spec: str | Path, scene: SceneConfig | None = None, image_size_px: int = 128,
                  device: str = "auto", backend: str = "torch", window: str | Path | None = None
                  ) -> DetectorProtocol:
    """Resolve ``spec`` to a detector: ``"colour"`` for the stand-in, else a vision checkpoint.

    Args:
        spec: ``"colour"`` or a checkpoint (a run folder or a checkpoint folder).
        scene: the scene (the stand-in's default camera and planes).
        image_size_px: frame size (the stand-in's default camera).
        device: torch device for the checkpoint ("auto" picks).
        backend: the checkpoint's network runtime, "torch" or "onnxruntime" (the stand-in
            has no network and ignores it).
        window: a lighter checkpoint for the tracker's windows (``EnvConfig.window_detector``),
            or None.

    Raises:
        UserError: the checkpoint is missing or cannot be read.
    """
    if str(spec) == COLOUR:
        if window is not None:
            raise UserError(f"--window-detector {window}: the colour stand-in has no network to replace; "
                            "give a checkpoint as the detector")
        from dataclasses import replace

        scene = scene if scene is not None else SceneConfig()
        cam = replace(scene.camera, width=image_size_px, height=image_size_px)
        log.info("detector: the built-in colour-threshold stand-in (not the ResNet18-UNet)")
        return ColourDetector(cam.K, cam.T_cam_world, scene.ball_start_xyz[2], scene.bucket.rim_z)
    path = Path(spec)
    if not path.exists():
        raise UserError(f"detector checkpoint {path} does not exist: train one with "
                        f"`python -m vision train` or pass --detector {COLOUR}")
    if window is not None and not Path(window).exists():
        raise UserError(f"window detector checkpoint {window} does not exist: train one with "
                        "`python -m vision train --encoder-depth 3 --crop 32`")
    from vision import Detector

    try:
        return Detector.load(path, device=device, backend=backend, window=window)
    except (OSError, ValueError, KeyError, RuntimeError) as exc:
        raise UserError(f"cannot load detector checkpoint {path}: {exc}") from exc


def perception_for(config: Any, scene: SceneConfig, layout: ObservationLayout, detector: Any = None,
                   looks: RandomizationConfig | None = None,
                   ) -> tuple[Perception, bool, RandomizationConfig | None]:
    """An env's perception: its source, whether it defers (detector mode without a detector),
    and detector mode's look ranges (None in oracle mode).

    Args:
        config: the env's :class:`~rl.env.config.EnvConfig`.
        scene: the world's config (the priors, the stand-in's camera).
        layout: the task's observation layout.
        detector: a detector, a checkpoint, ``"colour"``, or None.
        looks: the look ranges to use; None: :func:`resolve_looks`.
    """
    if config.source == "oracle":
        return Perception(OracleSource(), layout, nominal_priors(scene)), False, None
    if isinstance(detector, str):
        detector = load_detector(detector, scene, config.image_size_px, backend=config.detector_backend,
                                 window=config.window_detector)
    if looks is None:
        looks = resolve_looks(config.appearance, detector)[0]
    return frame_perception(config, scene, layout, detector, looks), detector is None, looks


def frame_perception(config: Any, scene: SceneConfig, layout: ObservationLayout, detector: Any,
                     looks: RandomizationConfig | None, n_envs: int = 1) -> Perception:
    """The perception of detector or tracker mode for ``n_envs`` envs: the detector (None:
    the oracle, for an env whose perception is done by its vector env), and per env a
    last-estimate filter (detector mode) or a :class:`rl.perception.tracking.TrackerFilter`."""
    source = DetectorSource(detector) if detector is not None else OracleSource()
    make_filter = None
    if config.source == "tracker":
        from functools import partial

        from rl.perception.tracking import TrackerFilter, tracker_config_for

        radii = tuple(getattr(looks, "ball_radii", ()) or ())
        tracker = tracker_config_for(scene, (min(radii), max(radii)) if radii else None)
        noise = getattr(detector, "tracker_noise", None)  # fitted to the network (vision fit-tracker)
        if noise:
            tracker = replace(tracker, **noise)
        make_filter = partial(TrackerFilter, tracker, window_px=config.window_px)
    return Perception(source, layout, nominal_priors(scene), n_envs, make_filter)


def resolve_looks(appearance: str | None, detector: Any) -> tuple[RandomizationConfig, str]:
    """The look randomisation of detector mode, and a word on where it came from.

    Args:
        appearance: a preset name (``none``, ``light``, ``full``) or a JSON config file;
            None: the detector's own training-set config (``detector.json``), the
            stand-in's :data:`COLOUR_PRESET`, or ``full`` with a warning for a checkpoint
            that does not record it.
        detector: the detector (or None when it is not known here).
    """
    if appearance is not None:
        return load_randomization(appearance), str(appearance)
    own = getattr(detector, "randomization", None)
    if isinstance(own, dict) and isinstance(own.get("config"), dict):
        try:
            return randomization_from_dict(own["config"]), f"the detector's training set ({own.get('preset', '?')})"
        except ValueError as exc:
            raise UserError(f"the detector's randomisation config does not fit this sim ({exc}): "
                            "pass --appearance PRESET") from exc
    if isinstance(own, dict) and own.get("preset"):
        return load_randomization(own["preset"]), str(own["preset"])
    if detector is not None:
        log.warning("the detector's checkpoint does not record its training set's randomisation: "
                    "using the 'full' preset (pass --appearance to choose)")
    return load_randomization("full"), "full"
