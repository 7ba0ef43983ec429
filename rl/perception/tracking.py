"""The ``tracker`` perception source: the detector's frames through :class:`vision.BallTracker`.

Each env's :class:`TrackerFilter` takes the place of detector mode's last-estimate filter:
the detector finds the ball's silhouette in every frame, the tracker turns the stream into
the ball's 3-D position and velocity (which fill the velocity slots the ``aim`` level's
layout reserves; the oracle gives the true velocity), and the bucket, which is static, is
taken from the first frame that finds it and then kept for the episode. The tracker's
geometry comes from the level's world (:func:`tracker_config_for`): sim is the one source
of the table's and the bucket's numbers, vision's defaults only restate them.

The tracker reads the camera the detector is told (on the ``aim`` level the one calibrated from
the table's markers at each reset), never the simulator's.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from kinematics.camera import PinholeCamera
from rl.perception.core import Estimate, View
from rl.perception.native import to_frame_px
from sim import SceneConfig
from vision.tracking import (
    BallObservation,
    BallTracker,
    TrackerConfig,
    TrackState,
    next_window,
    tracker_config_for_scene,
)
from vision.types import Detection, all_finite

__all__ = ["TrackerFilter", "track_frames", "tracker_config_for"]


def tracker_config_for(scene: SceneConfig, radius_range_m: tuple[float, float] | None = None) -> TrackerConfig:
    """The tracker's geometry for a level's world: frame rate, gravity, table, bucket, the
    contacts' friction and restitution, ball radii.

    Args:
        scene: the level's world.
        radius_range_m: the looks' ball radii (min, max); None: the world's ball radius +-2 mm.
    """
    t, k, b = scene.table, scene.bucket, scene.ball
    r = b.radius
    radii = radius_range_m if radius_range_m is not None else (r - 0.002, r + 0.002)
    return tracker_config_for_scene(
        fps=1.0 / scene.physics.control_dt_s, gravity_mps2=-scene.physics.gravity, table_top_z=t.top_z,
        table_x_range_m=(t.x_min, t.x_max), table_half_width_m=t.half_width, table_friction=t.lateral_friction,
        bucket_inner_half_extent_m=k.inner_half_extent, bucket_rim_z=k.rim_z, bucket_floor_z=k.floor_top_z,
        bucket_wall_thickness_m=k.wall_thickness, bucket_friction=k.lateral_friction,
        bucket_restitution=k.restitution, ball_friction=b.lateral_friction, ball_restitution=b.restitution,
        radius_range_m=(radii[0], radii[1]), radius_prior_m=float(np.mean(radii)),
        bucket_centre_xy=(k.centre_xyz[0], k.centre_xyz[1]))


class TrackerFilter:
    """One env's tracker: detections in, estimates (with the ball's velocity) out.

    The same interface as :class:`rl.perception.core.LastEstimateFilter`: :meth:`reset` at a new
    episode, :meth:`update` with each detection, :meth:`skip` for a frame not detected
    (the tracker predicts across it), :attr:`last`.

    Args:
        config: the tracker's geometry and noise (:func:`tracker_config_for`).
        ball_prior_xyz: ``(3,)`` ball estimate before the first lock.
        bucket_prior_xyz: ``(3,)`` bucket estimate (rim height) before the first detection.
        window_px: the fast path's window side (0: the full frame every step). Once the
            track is locked and measured last frame, :meth:`window_box` asks the env for a
            ``window_px`` square around the ball's predicted pixel only; after a miss it asks
            for the full frame again (re-acquisition).
    """

    def __init__(self, config: TrackerConfig, ball_prior_xyz: np.ndarray, bucket_prior_xyz: np.ndarray,
                 window_px: int = 0) -> None:
        self.config, self.window_px = config, int(window_px)
        self.tracker = BallTracker(config)
        self._prior = (np.asarray(ball_prior_xyz, float).copy(), np.asarray(bucket_prior_xyz, float).copy())
        self.state: TrackState | None = None
        self.reset()

    def reset(self) -> None:
        """A new episode: forget the track and the bucket; the tracker starts on the next frame."""
        self.ball_xyz, self.bucket_xyz = (p.copy() for p in self._prior)
        self.velocity = np.zeros(3)
        self._bucket_found, self._started, self.state = False, False, None
        self.last = Estimate(self.ball_xyz.copy(), self.bucket_xyz.copy(), False, False, self.velocity.copy())

    def _start(self, det: Detection, view: View | None) -> None:
        if view is None or view.K is None or view.T_cam_world is None or view.rgb is None:
            raise ValueError("tracker mode needs each view's frame and camera")
        if view.window is not None:
            raise ValueError("an episode's first view must be the full frame")
        h, w = view.rgb.shape[:2]
        self.camera = PinholeCamera(np.asarray(view.K, float), np.asarray(view.T_cam_world, float), w, h)
        self.tracker.reset(self.camera, bucket_centre_xy=tuple(self.bucket_xyz[:2]))  # type: ignore[arg-type]
        self._started = True

    def update(self, det: Detection, view: View | None = None) -> Estimate:
        """Take one frame's detection (and the view it came from: its camera)."""
        if not self._bucket_found and det.bucket_found and all_finite(det.bucket_xyz_world):
            self.bucket_xyz, self._bucket_found = np.asarray(det.bucket_xyz_world, float), True
            if self._started:  # the bucket showed up after the first frame: the outcome's geometry
                self.tracker.set_bucket_centre(tuple(self.bucket_xyz[:2]))  # type: ignore[arg-type]
        if not self._started:
            self._start(det, view)
        obs = BallObservation.from_detection(det)
        if view is not None and view.window is not None and obs.found:  # window pixels -> the frame's
            obs = _in_frame(obs, view, self.camera.K) if view.native is not None else \
                replace(obs, u_px=obs.u_px + view.window[0], v_px=obs.v_px + view.window[1], window=view.window)
        state = self.tracker.update(obs)
        early = state.regime == "none" and det.ball_found and all_finite(det.ball_xyz_world)
        if early:  # before the track locks: the detection itself
            self.ball_xyz = np.asarray(det.ball_xyz_world, float)
        return self._take(state, early)

    def window_box(self) -> tuple[int, int, int, int] | None:
        """The window ``(u0, v0, w, h)`` of the full frame to render and detect next, around the
        ball's predicted pixel; None: the full frame (no window asked for, no locked track, or
        the last frame had no measurement)."""
        if not self._started:
            return None
        return next_window(self.state, self.camera, self.window_px, self.config.fps)

    def skip(self) -> Estimate:
        """A frame without a detection: the tracker predicts (before its first frame: the last)."""
        return self._take(self.tracker.update(None)) if self._started else self.last

    def _take(self, state: TrackState, detected: bool = False) -> Estimate:
        """The estimate from the tracker's state (``detected``: found, though not yet tracked)."""
        self.state = state
        if state.regime != "none" and all_finite(state.xyz):
            self.ball_xyz, self.velocity = np.asarray(state.xyz, float), np.asarray(state.velocity, float)
        self.last = Estimate(self.ball_xyz, self.bucket_xyz, bool(state.found or detected), self._bucket_found,
                             self.velocity)
        return self.last


def _in_frame(obs: BallObservation, view: View, K_frame: np.ndarray) -> BallObservation:
    """A measurement in a window of the sensor at native resolution, in the acquisition frame's
    pixels (the tracker's): the same rays, the radius and mass scaled, the window's corners too."""
    _, _, w, h = view.window  # type: ignore[misc]
    uv, a, b = to_frame_px(np.array([[obs.u_px, obs.v_px], [0.0, 0.0], [w, h]], float), view.K, K_frame)
    s = float(K_frame[0, 0] / view.K[0, 0])
    mass = None if obs.mass_px is None else obs.mass_px * s * s
    return replace(obs, u_px=float(uv[0]), v_px=float(uv[1]), radius_px=obs.radius_px * s, mass_px=mass,
                   window=(float(a[0]), float(a[1]), float(b[0] - a[0]), float(b[1] - a[1])))


def track_frames(detections: list[Detection | None], frames: list[np.ndarray], K: np.ndarray,
                 T_cam_world: np.ndarray, scene: SceneConfig) -> list[np.ndarray]:
    """The ball's path as the tracker sees it, from one episode's frames (60 a second, as
    :class:`rl.env.recording.Recorder` keeps them, roll-out included) and their detections.

    Returns:
        ``(3,)`` positions, metres, for the frames from the first lock on (NaN while lost).
    """
    filt = TrackerFilter(tracker_config_for(scene), np.asarray(scene.ball_start_xyz, float),
                         np.array([*scene.bucket.centre_xyz[:2], scene.bucket.rim_z]))
    path = []
    for det, rgb in zip(detections, frames, strict=True):
        if det is None:
            continue
        filt.update(det, View(np.full(3, np.nan), np.full(3, np.nan), rgb, K, T_cam_world))
        st = filt.state
        if st is not None and st.regime != "none":
            path.append(np.asarray(st.xyz, float) if not st.lost else np.full(3, np.nan))
    return path
