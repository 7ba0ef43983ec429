"""``python -m vision track-benchmark``: the 3-D ball tracker on rendered strike episodes.

Each episode of a sequence dataset (``python -m datagen render-seq``) goes through the
segmentation (a detector checkpoint, or ``truth``: the ground-truth masks, which isolates
the tracker from the network), the geometry (:func:`vision.detector.analyse_frame`, each
frame's stored ``K`` and ``T_cam_world``) and :class:`vision.tracking.tracker.BallTracker`. The
tracker is reset per episode with the first frame's camera and the bucket centre detected
on the first frame that shows it (the bucket is static). Its estimates are compared with
the per-frame ground truth by true phase; its judged outcome with the episode's outcome.

The baseline beside the tracker: the per-frame detection on the table plane (what
:class:`vision.Detector` returns, the paper's method), which cannot see height.
"""

from __future__ import annotations

import dataclasses
import json
import logging
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from armstrike import UserError, progress
from kinematics.camera import PinholeCamera, window_intrinsics
from vision.config import TrackBenchmarkArgs
from vision.sequences import Episode, SequenceIndex, read_episode_frames, read_sequences
from vision.tracking.manifest import (
    exposure_lag_s,
    scene_from_manifest,
    tracker_config_from_manifest,
)
from vision.tracking.metrics import (
    LOST_RUN_FRAMES,
    TARGETS,
    VISIBLE_FRACTION,
    after_bucket_contact,
    summarise,
)
from vision.tracking.tracker import BallTracker
from vision.tracking.types import BallObservation, TrackerConfig
from vision.tracking.window import next_window

__all__ = ["EpisodeTrack", "TARGETS", "exposure_lag_s", "scene_from_manifest", "summarise", "track_benchmark",
           "tracker_config_from_manifest"]

log = logging.getLogger(__name__)

# -- one episode ---------------------------------------------------------------------------------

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


class _Segmenter:
    """Frames -> :class:`FrameAnalysis` list: the detector, or the ground-truth masks."""

    def __init__(self, args: TrackBenchmarkArgs, index: SequenceIndex) -> None:
        from vision.detector import Detector

        self.truth = args.checkpoint == "truth"
        self.detector = None if self.truth else Detector.load(args.checkpoint, device=args.device,
                                                              threads=args.threads,
                                                              window=args.window_checkpoint)
        if self.detector is not None:
            size = self.detector.frame_size
            if size != (index.resolution, index.resolution):
                raise UserError(f"{index.root}: {index.resolution} px frames, but the checkpoint's frames "
                                f"are {size[0]}x{size[1]}: render the sequences at that resolution")
        self.scene = scene_from_manifest(index.manifest) if self.truth else self.detector.config

    def __call__(self, rgbs: np.ndarray, masks: np.ndarray, K: np.ndarray, T: np.ndarray) -> list:
        from vision.detector import analyse_frame

        if self.detector is not None:
            return self.detector.analyse_batch(rgbs, K, T)
        return [analyse_frame(m, None, k, t, self.scene) for m, k, t in zip(masks, K, T, strict=True)]

    def window(self, rgb: np.ndarray, mask: np.ndarray, K: np.ndarray, T: np.ndarray,
               box: tuple[int, int, int, int]) -> Any:
        """The analysis of one frame's window ``box`` (cut from the frame: a render's pixels)."""
        from vision.detector import analyse_frame

        u0, v0, w, h = box
        Kw = window_intrinsics(K, box)
        if self.detector is not None:
            return self.detector.analyse_windows(rgb[None, v0:v0 + h, u0:u0 + w], Kw[None], T[None])[0]
        return analyse_frame(mask[v0:v0 + h, u0:u0 + w], None, Kw, T, self.scene, find_bucket=False,
                             baselines=False)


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


# -- the command -------------------------------------------------------------------------------

def track_benchmark(args: TrackBenchmarkArgs) -> dict[str, Any]:
    """Run the tracker over the dataset; write ``report.md``, ``metrics.json``, ``episodes.jsonl``,
    ``frames.jsonl`` and the plots to ``args.out``. Returns the metrics."""
    import torch

    from vision.tracking.report import write_track_report

    if args.batch_size < 1 or args.gallery < 0 or args.window_px < 0:
        raise UserError("--batch-size must be at least 1, --gallery and --window-px at least 0")
    if args.window_checkpoint is not None and (not args.window_px or args.checkpoint == "truth"):
        raise UserError("--window-checkpoint segments the fast path's windows: give --window-px and a --checkpoint")
    if args.threads:
        torch.set_num_threads(args.threads)
    index = read_sequences(args.data)
    segment = _Segmenter(args, index)
    config = tracker_config_from_manifest(index.manifest)
    if segment.truth:  # the true masks are the frame's time's; only the RGB is blurred
        config = dataclasses.replace(config, exposure_lag_s=0.0)
    noise = segment.detector.tracker_noise if segment.detector is not None else None
    if noise and args.tracker_noise == "checkpoint":
        config = dataclasses.replace(config, **noise)
    try:
        args.out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise UserError(f"cannot create --out {args.out}: {exc.strerror}") from exc
    episodes = index.episodes[:args.max_episodes] if args.max_episodes is not None else index.episodes
    if not episodes:
        raise UserError(f"{args.data}: no episodes to track (--max-episodes {args.max_episodes})")
    tracks, seg_ms, win_ms = [], [], []
    for ep in progress(episodes, desc="track-benchmark", unit="episode"):
        rgbs, masks = read_episode_frames(index, ep)
        K, T = ep.array("K"), ep.array("T_cam_world")
        if args.window_px:  # the fast path: frame by frame, as the tracker asks
            def full(i: int, rgbs=rgbs, masks=masks, K=K, T=T) -> Any:
                t0 = time.perf_counter()
                out = segment(rgbs[i:i + 1], masks[i:i + 1], K[i:i + 1], T[i:i + 1])[0]
                seg_ms.append(1000 * (time.perf_counter() - t0))
                return out

            def window(i: int, box: tuple[int, int, int, int], rgbs=rgbs, masks=masks, K=K, T=T) -> Any:
                t0 = time.perf_counter()
                out = segment.window(rgbs[i], masks[i], K[i], T[i], box)
                win_ms.append(1000 * (time.perf_counter() - t0))
                return out

            tracks.append(track_episode(ep, full, config, (args.window_px, window)))
            continue
        analyses = []
        for s in range(0, len(ep), args.batch_size):
            sl = slice(s, s + args.batch_size)
            t0 = time.perf_counter()
            analyses += segment(rgbs[sl], masks[sl], K[sl], T[sl])
            seg_ms.append(1000 * (time.perf_counter() - t0) / len(K[sl]))
        tracks.append(track_episode(ep, analyses, config))
    update_ms = np.concatenate([t.update_ms for t in tracks])
    metrics: dict[str, Any] = {
        "checkpoint": args.checkpoint, "data": str(args.data), "dataset_manifest_sha256": index.manifest_sha256,
        "exposure_s": float(index.manifest["config"].get("exposure_s", 0.0)),
        "window": {"px": args.window_px, "checkpoint": None if args.window_checkpoint is None else str(args.window_checkpoint),
                   "windowed_share": float(np.mean(np.concatenate([t.windowed for t in tracks])))},
        "tracker_noise": "fitted (the checkpoint's tracker.json)" if noise and args.tracker_noise == "checkpoint"
        else "the true masks' defaults",
        **summarise(tracks),
        "cost_ms_per_frame": {
            "segmentation_and_geometry" if segment.detector else "geometry_of_truth_masks":
                {"median": float(np.median(seg_ms)), "p90": float(np.percentile(seg_ms, 90))},
            "tracker_update": {"median": float(np.median(update_ms)), "p95": float(np.percentile(update_ms, 95))},
            **({"window_segmentation_and_geometry": {"median": float(np.median(win_ms)),
                                                     "p90": float(np.percentile(win_ms, 90))}} if win_ms else {}),
            "batch_size": args.batch_size if not args.window_px else 1,
            "device": str(segment.detector.device) if segment.detector else "cpu",
            "torch_threads": torch.get_num_threads(),
        },
        "tracker_config": dataclasses.asdict(config),
    }
    (args.out / "metrics.json").write_text(json.dumps(metrics, indent=1) + "\n")
    (args.out / "episodes.jsonl").write_text("".join(json.dumps(t.summary()) + "\n" for t in tracks))
    (args.out / "frames.jsonl").write_text("".join(_frame_lines(t) for t in tracks))
    write_track_report(args.out, metrics, tracks, index, args.gallery)
    return metrics


def _frame_lines(t: EpisodeTrack) -> str:
    def r(a: np.ndarray) -> list[float | None]:
        return [None if not np.isfinite(x) else round(float(x), 6) for x in a]

    return "".join(json.dumps({
        "episode": t.episode, "t": i, "phase": t.phase[i], "phase_physical": t.phase_physical[i],
        "xyz_true": r(t.xyz_true[i]), "xyz": r(t.xyz[i]), "velocity_true": r(t.v_true[i]), "velocity": r(t.v[i]),
        "found": bool(t.found[i]), "predicted": bool(t.predicted[i]), "regime": t.regime[i],
        "visible": bool(t.visible[i]),
    }) + "\n" for i in range(len(t.phase)))
