"""Perception's core: views in, ball and bucket estimates out, batched over envs.

A :class:`View` of each observation (the rendered frame with the camera the detector is
told, and the simulator's truth) goes to a :class:`Perception`, which runs its source once
over a batch of views, keeps each env's last good estimate across misses
(:class:`LastEstimateFilter`, or :class:`rl.perception.tracking.TrackerFilter` in tracker
mode) and writes the estimates into the observations through the task's layout. The
wrappers of :mod:`rl.perception.wrappers` use it for one env or for a vector env's chunk;
:mod:`rl.perception.factory` builds it. The sources:

- :class:`OracleSource`: the simulator's state (no frame needed);
- :class:`DetectorSource`: a :class:`~vision.types.DetectorProtocol` on the frames
  (the ResNet18-UNet ``vision.Detector``, or :class:`rl.perception.colour_detector.ColourDetector`);
  in tracker mode its detections go through a :class:`rl.perception.tracking.TrackerFilter` per env
  (the ball's 3-D position and velocity) instead of the last-estimate filter.

This module depends on vision only through :class:`vision.types.DetectorProtocol`.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace
from typing import Any, NamedTuple, Protocol

import numpy as np

from rl.env.observation import ObservationLayout
from rl.perception.config import CONFIRM_READS, JUMP_M, EstimateNoise
from rl.perception.native import NativeReads, NativeSensor
from rl.perception.noise import EstimateNoiser
from sim import SceneConfig
from vision.types import Detection, DetectorProtocol

__all__ = ["CONFIRM_READS", "JUMP_M", "DetectorSource", "Estimate", "Job", "LastEstimateFilter", "OracleSource",
           "Perception", "Source", "View", "nominal_priors"]

_ZERO3 = np.zeros(3)
_ZERO3.flags.writeable = False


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
        native: the sensor at its native resolution, to read regions of interest from
            (:class:`~rl.perception.native.NativeSensor`; ``PerceptionConfig.sensor_px``); None: none.
    """

    ball_xyz: np.ndarray
    bucket_xyz: np.ndarray
    rgb: np.ndarray | None = None
    K: np.ndarray | None = None
    T_cam_world: np.ndarray | None = None
    window: tuple[int, int, int, int] | None = None
    native: NativeSensor | None = None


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
        obstacles: ``(k, 4)`` the obstacle posts read this episode (x, y, radius, top z,
            metres, world), for a layout with their slots; None: none read (yet).
    """

    ball_xyz_world: np.ndarray
    bucket_xyz_world: np.ndarray
    ball_found: bool
    bucket_found: bool
    ball_velocity_xyz: np.ndarray | None = None
    obstacles: np.ndarray | None = None


def nominal_priors(scene: SceneConfig) -> tuple[np.ndarray, np.ndarray]:
    """The estimates before any detection: the ball's nominal start and the bucket's nominal
    centre at rim height, ``(3,)`` each, metres, world."""
    k = scene.bucket
    return (np.asarray(scene.ball_start_xyz, dtype=float),
            np.array([k.centre_xyz[0], k.centre_xyz[1], k.rim_z]))


class LastEstimateFilter:
    """Keeps the last good ball and bucket estimates of one env across misses, and holds back
    ball reads that jump.

    In detector mode the ball rests, or rolls a few millimetres a step, until the arm strikes it,
    and the strike ends the episode; a read that lands :data:`JUMP_M` or more from the last one
    taken (on a hard scene, the silhouette of a shadow or of a ball-coloured patch) is kept back,
    the last estimate standing in for it, until :data:`CONFIRM_READS` consecutive reads agree on
    the new place. An episode's first read is taken as it is.

    Args:
        ball_prior_xyz: ``(3,)`` estimate used before the first detection (the nominal start).
        bucket_prior_xyz: ``(3,)`` likewise for the bucket.
        jump_m: the jump gate (0: none, every read taken).
        confirm_reads: the reads that confirm a jump.

    Attributes:
        held: ball reads held back as jumps this episode (those later confirmed included).
    """

    def __init__(self, ball_prior_xyz: np.ndarray, bucket_prior_xyz: np.ndarray, jump_m: float = JUMP_M,
                 confirm_reads: int = CONFIRM_READS) -> None:
        self._prior = (np.asarray(ball_prior_xyz, float).copy(), np.asarray(bucket_prior_xyz, float).copy())
        self.jump_m, self.confirm_reads = float(jump_m), int(confirm_reads)
        self.reset()

    def reset(self) -> None:
        """Forget the estimates (a new episode): fall back to the priors."""
        self.ball_xyz, self.bucket_xyz = (p.copy() for p in self._prior)
        self.last = Estimate(self.ball_xyz.copy(), self.bucket_xyz.copy(), False, False)
        self._ball_read, self._pending, self.held = False, [], 0

    def skip(self) -> Estimate:
        """No detection this step: the last estimate."""
        return self.last

    def window_box(self) -> None:
        """The window to render next (detector mode: none, always the full frame)."""
        return None

    def _jumps(self, a: np.ndarray, b: np.ndarray) -> bool:
        d0, d1 = float(a[0] - b[0]), float(a[1] - b[1])
        return d0 * d0 + d1 * d1 > self.jump_m * self.jump_m

    def _take_ball(self, xyz: np.ndarray) -> bool:
        """Whether the ball read ``xyz`` is taken (False: held back as a jump)."""
        if not self._ball_read or self.jump_m <= 0 or not self._jumps(xyz, self.ball_xyz):
            self._ball_read, self._pending = True, []
            return True
        if self._pending and self._jumps(xyz, self._pending[-1]):
            self._pending = []  # not the place the reads before it jumped to: start again
        self._pending.append(xyz)
        self.held += 1
        if len(self._pending) >= self.confirm_reads:  # confirmed: the ball is there
            self._pending = []
            return True
        return False

    def update(self, det: Detection, view: View | None = None) -> Estimate:
        """Take a detection; a miss (or a non-finite position, or a ball read held back as a
        jump) keeps the last estimate."""
        ball_ok = bool(det.ball_found) and bool(np.all(np.isfinite(det.ball_xyz_world)))
        bucket_ok = bool(det.bucket_found) and bool(np.all(np.isfinite(det.bucket_xyz_world)))
        # Detections' arrays are never changed in place (sources make new ones), so the
        # filter and its estimates may share them.
        if ball_ok:
            ball_ok = self._take_ball(np.asarray(det.ball_xyz_world, dtype=float))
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
        native: reads the ball and the bucket of each full frame again at the sensor's native
            resolution (views that carry a ``native`` sensor); None: the frames' detections.
    """

    needs_frame = True

    def __init__(self, detector: DetectorProtocol, native: NativeReads | None = None) -> None:
        self.detector, self.native = detector, native

    def estimate(self, views: Sequence[View]) -> list[Detection]:
        """Detect the views' frames, each with its own camera: the full frames in one batch,
        the windows (the tracker's fast path) in one batch per window size; windows of the
        sensor at native resolution with the native reads' detector, and the full frames' ball
        and bucket read again at that resolution (:class:`~rl.perception.native.NativeReads`)."""
        out: list[Detection | None] = [None] * len(views)
        groups: dict[tuple[bool, bool, tuple[int, ...]], list[int]] = {}
        for k, v in enumerate(views):  # a window with a native sensor is one of its windows
            key = (v.window is not None, v.window is not None and v.native is not None, v.rgb.shape)  # type: ignore[union-attr]
            groups.setdefault(key, []).append(k)
        for (windowed, native, _), idx in groups.items():
            rgbs = np.stack([views[k].rgb for k in idx])
            Ks = np.stack([views[k].K for k in idx])
            Ts = np.stack([views[k].T_cam_world for k in idx])
            detector = self.native.detector if native and self.native is not None else self.detector
            detect = getattr(detector, "detect_windows", None) if windowed else None
            dets = (detect or detector.detect_batch)(rgbs, Ks, Ts)
            for k, d in zip(idx, dets, strict=True):
                out[k] = d
        if self.native is not None:
            return self.native.refine(views, out)  # type: ignore[arg-type]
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
    """The first observation of an episode: the env's filter (and its estimate noise) starts over first."""
    tip_xyz: np.ndarray | None = None
    """``(3,)`` the bat tip of the observation, metres, float64 (None: the float32 observation's)."""
    ball_velocity_xyz: np.ndarray | None = None
    """``(3,)`` the simulator's ball velocity, m/s: the oracle's answer (None: zero)."""
    noise_seed: int | None = None
    """A new episode's estimate-noise seed (:func:`~rl.perception.noise.episode_seed`, drawn by its sensor at the reset)."""


class Perception:
    """A source, one :class:`LastEstimateFilter` per env (or the tracker's filter) and, where
    the run injects it, one :class:`EstimateNoiser` per env; estimates written into observations.

    For a layout with obstacle slots, each env's posts are read once an episode: from the
    first full frame in which the source finds any (the arm starts out of view), kept while
    the episode lasts (the posts stand still, and the arm hides them later), and written
    into the slots (zeros until then).

    Args:
        source: where estimates come from.
        layout: the task's observation layout (where the ball and the bucket go).
        priors: ``(ball, bucket)`` ``(3,)`` estimates before the first detection.
        n_envs: envs served (their indices are 0..n_envs-1).
        post_top_z: the posts' top, metres, world (the slots' fourth value), for a layout
            with obstacle slots.
        noise: the estimate noise added to each estimate (None or inactive: none).
    """

    def __init__(self, source: Source, layout: ObservationLayout,
                 priors: tuple[np.ndarray, np.ndarray], n_envs: int = 1,
                 make_filter: Callable[[np.ndarray, np.ndarray], Any] | None = None,
                 post_top_z: float | None = None, noise: EstimateNoise | None = None) -> None:
        self.source, self.layout = source, layout
        self.noisers = [EstimateNoiser(noise) for _ in range(n_envs)] if noise is not None and noise.active else None
        make = make_filter or LastEstimateFilter
        self.filters = [make(*priors) for _ in range(n_envs)]
        self.post_top_z = post_top_z
        reads_posts = layout.obstacles is not None and source.needs_frame  # the oracle's are the task's own
        if reads_posts and post_top_z is None:
            raise ValueError("a layout with obstacle slots needs the posts' top (post_top_z)")
        self.post_slots = layout.post_slots if reads_posts else 0
        self.posts: list[np.ndarray | None] = [None] * n_envs
        """Each env's posts read this episode, ``(k, 4)``; None: none yet."""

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
                self.posts[job.env] = None
            est = filt.update(dets[k], job.view) if k in dets else filt.skip()
            if self.post_slots:
                if k in dets and self.posts[job.env] is None and dets[k].obstacles and job.view.window is None:  # type: ignore[union-attr]
                    found = dets[k].obstacles[:self.post_slots]
                    self.posts[job.env] = np.array([(x, y, r, self.post_top_z) for x, y, r in found])
                est = replace(est, obstacles=self.posts[job.env])
            out.append(est)
        return out

    def apply(self, obs: np.ndarray, jobs: Sequence[Job]) -> list[Estimate]:
        """:meth:`estimate`, plus the estimate noise, written into ``obs[job.row]`` (in place)
        through the layout; returns the estimates (before the noise).

        The ball's velocity slot (where the layout has one) gets the estimate's velocity, or
        zero where the source estimates none: an observation never shows the simulator's,
        save the oracle's (the job's ``ball_velocity_xyz``). The vectors to the bat tip use
        the job's ``tip_xyz`` where it has one (the float64 tip, as
        :meth:`rl.env.core.BucketStrikeEnv.observation` uses), else the float32 observation's.
        """
        out = self.estimate(jobs)
        truth_velocity = not self.source.needs_frame
        for job, est in zip(jobs, out, strict=True):
            ball, bucket = est.ball_xyz_world, est.bucket_xyz_world
            if self.noisers is not None:
                noiser = self.noisers[job.env]
                if job.new_episode:
                    assert job.noise_seed is not None, "a new episode's sight carries its noise seed"
                    noiser.start(job.noise_seed)
                ball, bucket = noiser(ball, bucket)
            velocity = job.ball_velocity_xyz if truth_velocity else est.ball_velocity_xyz
            obs[job.row] = self.layout.with_estimate(obs[job.row], ball, bucket,
                                                     _ZERO3 if velocity is None else velocity, job.tip_xyz)
            self.write_posts(obs[job.row], est)
        return out

    def write_posts(self, obs: np.ndarray, est: Estimate) -> np.ndarray:
        """``obs`` (one observation, in place) with the estimate's posts in the obstacle slots
        (zeros where none were read), where this perception reads posts; else unchanged."""
        if self.post_slots:
            self.layout.with_posts(obs, est.obstacles if est.obstacles is not None else np.zeros((0, 4)))
        return obs
