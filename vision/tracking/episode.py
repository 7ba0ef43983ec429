"""One episode through the tracker: :func:`track_episode` runs a fresh
:class:`~vision.tracking.tracker.BallTracker` over a sequence episode's frame analyses and
returns an :class:`EpisodeTrack`, its truth beside the tracker's output frame by frame, which
:mod:`vision.tracking.metrics` summarises and :mod:`vision.tracking.report` draws
(``python -m vision track-benchmark``, :mod:`vision.tracking.benchmark`).
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from kinematics.camera import PinholeCamera
from vision.sequences import Episode
from vision.tracking.tracker import BallTracker
from vision.tracking.types import BallObservation, TrackerConfig
from vision.tracking.window import next_window

__all__ = ["BOUNCE_DV_MPS", "LOST_RUN_FRAMES", "NEAR_BUCKET_M", "VISIBLE_FRACTION", "EpisodeTrack",
           "after_bucket_contact", "track_episode"]

VISIBLE_FRACTION = 0.5
"""A ball in view with at least this visible fraction should be measured (continuity)."""
LOST_RUN_FRAMES = 3
"""An episode is lost when the ball is visible and unmeasured this many frames in a row."""
BOUNCE_DV_MPS = 0.1
"""A true velocity change this far from free flight's (gravity's) between frames near the
bucket is a contact with its rim or walls: the airborne frames after one are split out."""
NEAR_BUCKET_M = 0.1
"""How near the bucket's centre (horizontally) a contact counts as the bucket's (its outer
half-extent, 56 mm, plus the largest ball and a margin), metres."""


def after_bucket_contact(xyz: np.ndarray, v: np.ndarray, bucket_xy: np.ndarray, fps: float,
                         gravity_mps2: float) -> np.ndarray:
    """``(N,)`` whether the ball has hit the bucket by each frame: its true velocity ``v``
    ``(N, 3)`` changed by more than :data:`BOUNCE_DV_MPS` from free flight's between two frames
    within :data:`NEAR_BUCKET_M` of the bucket's centre (``xyz`` ``(N, 3)``, metres)."""
    dv = v[1:] - v[:-1] - np.array([0.0, 0.0, -gravity_mps2 / fps])
    near = np.linalg.norm(xyz[1:, :2] - bucket_xy, axis=1) < NEAR_BUCKET_M
    hit = np.concatenate([[False], near & (np.linalg.norm(dv, axis=1) > BOUNCE_DV_MPS)])
    return np.logical_or.accumulate(hit)


@dataclass
class EpisodeTrack:
    """One episode's truth beside the tracker's output, frame by frame (``N`` frames).

    Attributes:
        episode: episode number. outcome / judged: true and judged outcome.
        xyz_true, v_true: ``(N, 3)`` ball centre (m) and velocity (m/s), world.
        xyz, v: ``(N, 3)`` the tracker's (NaN where it has no state).
        xyz_plane: ``(N, 3)`` the per-frame detection on the table plane (NaN if not found).
        has_state: ``(N,)`` the track is live (locked, not lost).
        found, predicted: ``(N,)`` a measurement was used / the live track had none.
        regime: the tracker's regime per frame. phase, phase_physical: the true labels.
        visible: ``(N,)`` in view with at least :data:`VISIBLE_FRACTION` visible.
        radius_m: the tracker's final ball radius; radius_true: the episode's.
        bucket_xy: the bucket centre given to the tracker (NaN: none found, the config's).
        bucket_true_xy: the true one.
        uv_true: ``(N, 2)`` the true centre's projection, pixels.
        update_ms: ``(N,)`` milliseconds of each ``BallTracker.update``.
        windowed: ``(N,)`` the frame was seen through the fast path's window only.
        after_contact: ``(N,)`` the ball has touched the bucket's rim or walls by this frame
            (:func:`after_bucket_contact`).
    """

    episode: int
    outcome: str
    judged: str
    xyz_true: np.ndarray
    v_true: np.ndarray
    xyz: np.ndarray
    v: np.ndarray
    xyz_plane: np.ndarray
    has_state: np.ndarray
    found: np.ndarray
    predicted: np.ndarray
    regime: list[str]
    phase: list[str]
    phase_physical: list[str]
    visible: np.ndarray
    radius_m: float
    radius_true: float
    bucket_xy: np.ndarray
    bucket_true_xy: np.ndarray
    uv_true: np.ndarray
    update_ms: np.ndarray
    windowed: np.ndarray | None = None
    after_contact: np.ndarray | None = None

    @property
    def error_mm(self) -> np.ndarray:
        """``(N,)`` 3-D position error, mm (NaN without a state)."""
        return 1000 * np.linalg.norm(self.xyz - self.xyz_true, axis=1)

    @property
    def longest_unmeasured_run(self) -> int:
        """Most frames in a row with the ball visible (and not yet off the table) and no
        measurement used."""
        best = run = 0
        for vis, used, phase in zip(self.visible, self.found, self.phase_physical, strict=True):
            run = run + 1 if vis and not used and phase != "off_table" else 0
            best = max(best, run)
        return best

    @property
    def lost(self) -> bool:
        """Visible but unmeasured for :data:`LOST_RUN_FRAMES` frames in a row."""
        return self.longest_unmeasured_run >= LOST_RUN_FRAMES

    def summary(self) -> dict[str, Any]:
        """Plain-JSON per-episode line."""
        err = self.error_mm
        worst = int(np.nanargmax(err)) if np.isfinite(err).any() else -1
        return {"episode": self.episode, "outcome": self.outcome, "judged": self.judged,
                "frames": len(err), "frames_with_state": int(self.has_state.sum()),
                "max_error_mm": float(err[worst]) if worst >= 0 else float("nan"), "worst_t": worst,
                "worst_phase": self.phase[worst] if worst >= 0 else None,
                "median_error_mm": float(np.nanmedian(err)) if worst >= 0 else float("nan"),
                "lost": self.lost, "longest_unmeasured_run": self.longest_unmeasured_run,
                "radius_mm": 1000 * self.radius_m, "radius_true_mm": 1000 * self.radius_true,
                "bucket_error_mm": float(1000 * np.linalg.norm(self.bucket_xy - self.bucket_true_xy))}


def _bucket_xy(analyses: list) -> np.ndarray:
    """The first frame's detected bucket centre (or the next frame's that shows it); NaN if none."""
    for a in analyses:
        if a.detection.bucket_found:
            return np.asarray(a.detection.bucket_xyz_world[:2], float)
    return np.full(2, np.nan)


def track_episode(episode: Episode, analyses: list | Callable[[int], Any], config: TrackerConfig,
                  window: tuple[int, Callable[[int, tuple[int, int, int, int]], Any]] | None = None
                  ) -> EpisodeTrack:
    """Run a fresh :class:`BallTracker` over one episode's analyses (one per frame).

    Args:
        episode: the episode (its frames' truth and cameras).
        analyses: one :class:`~vision.detector.FrameAnalysis` per full frame, or a function of
            the frame's index that gives it (called only for frames that need the full frame).
        config: the tracker's config.
        window: the fast path, ``(window_px, analyse_window)``: after each measured frame of
            a locked track the next frame is seen only through the window
            :func:`vision.tracking.window.next_window` gives, ``analyse_window(i, box)`` its
            analysis (pixels of the window, shifted here to the full frame's).
    """
    if callable(analyses):
        first = analyses(0)
        full = lambda i: first if i == 0 else analyses(i)  # noqa: E731 - frame 0 is seen once
    else:
        full = analyses.__getitem__
    f0 = episode.frames[0]
    w, h = f0["image_size"]
    camera = PinholeCamera(np.asarray(f0["K"], float), np.asarray(f0["T_cam_world"], float), w, h)
    bucket_xy = _bucket_xy([first] if callable(analyses) else analyses)  # the fast path: frame 0's
    tracker = BallTracker(config)
    tracker.reset(camera, bucket_centre_xy=None if np.isnan(bucket_xy).any() else tuple(bucket_xy))
    n = len(episode)
    xyz, v = np.full((n, 3), np.nan), np.full((n, 3), np.nan)
    has, found, pred, ms = (np.zeros(n, bool), np.zeros(n, bool), np.zeros(n, bool), np.zeros(n))
    windowed = np.zeros(n, bool)
    regime, plane, s = [], [], None
    for i in range(n):
        box = next_window(s, camera, window[0], config.fps) if window is not None else None
        a = window[1](i, box) if box is not None else full(i)  # type: ignore[index]
        obs = BallObservation.from_analysis(a)
        if box is not None:
            windowed[i] = True
            if obs.found:
                obs = dataclasses.replace(obs, u_px=obs.u_px + box[0], v_px=obs.v_px + box[1], window=box)
        plane.append(a.detection.ball_xyz_world if a.detection.ball_found else np.full(3, np.nan))
        t0 = time.perf_counter()
        s = tracker.update(obs)
        ms[i] = 1000 * (time.perf_counter() - t0)
        has[i] = s.regime != "none" and not s.lost
        if has[i]:
            xyz[i], v[i] = s.xyz, s.velocity
        found[i], pred[i] = s.found, s.predicted
        regime.append(s.regime)
    fr = episode.frames
    return EpisodeTrack(
        episode=episode.index, outcome=episode.outcome, judged=tracker.judged_outcome(),
        xyz_true=episode.array("ball_xyz_world"), v_true=episode.array("ball_velocity_xyz_world"),
        xyz=xyz, v=v, xyz_plane=np.array(plane, float), has_state=has, found=found, predicted=pred, regime=regime,
        phase=[f["phase"] for f in fr], phase_physical=[f["phase_physical"] for f in fr],
        visible=np.array([bool(f["ball_in_view"]) and f["ball_visible_fraction"] >= VISIBLE_FRACTION
                          for f in fr]),
        radius_m=tracker.radius_m, radius_true=float(episode.record["ball_radius_m"]),
        bucket_xy=bucket_xy, bucket_true_xy=np.asarray(episode.record["bucket"]["centre_xyz"][:2], float),
        uv_true=episode.array("ball_uv_px"), update_ms=ms, windowed=windowed,
        after_contact=after_bucket_contact(episode.array("ball_xyz_world"), episode.array("ball_velocity_xyz_world"),
                                           np.asarray(episode.record["bucket"]["centre_xyz"][:2], float),
                                           config.fps, config.gravity_mps2))
