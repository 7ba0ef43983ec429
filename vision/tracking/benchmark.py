"""``python -m vision track-benchmark``: the 3-D ball tracker on rendered strike episodes.

Each episode of a sequence dataset (``python -m datagen render-seq``) goes through the
segmentation (a detector checkpoint, or ``truth``: the ground-truth masks, which isolates
the tracker from the network), the geometry (:func:`vision.detector.analyse_frame`, each
frame's stored ``K`` and ``T_cam_world``) and :class:`vision.tracking.tracker.BallTracker`
(:func:`vision.tracking.episode.track_episode`). The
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
from typing import Any

import numpy as np

from armstrike import UserError, probe_out, progress
from kinematics.camera import window_intrinsics
from vision.config import TrackBenchmarkArgs
from vision.detector import Detector, analyse_frame
from vision.sequences import SequenceIndex, read_episode_frames, read_sequences
from vision.tracking.episode import EpisodeTrack, track_episode
from vision.tracking.manifest import scene_from_manifest, tracker_config_from_manifest
from vision.tracking.metrics import summarise
from vision.tracking.report import write_track_report

__all__ = ["track_benchmark"]

log = logging.getLogger(__name__)


class _Segmenter:
    """Frames -> :class:`FrameAnalysis` list: the detector, or the ground-truth masks."""

    def __init__(self, args: TrackBenchmarkArgs, index: SequenceIndex) -> None:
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
        if self.detector is not None:
            return self.detector.analyse_batch(rgbs, K, T)
        return [analyse_frame(m, None, k, t, self.scene) for m, k, t in zip(masks, K, T, strict=True)]

    def window(self, rgb: np.ndarray, mask: np.ndarray, K: np.ndarray, T: np.ndarray,
               box: tuple[int, int, int, int]) -> Any:
        """The analysis of one frame's window ``box`` (cut from the frame: a render's pixels)."""
        u0, v0, w, h = box
        Kw = window_intrinsics(K, box)
        if self.detector is not None:
            return self.detector.analyse_windows(rgb[None, v0:v0 + h, u0:u0 + w], Kw[None], T[None])[0]
        return analyse_frame(mask[v0:v0 + h, u0:u0 + w], None, Kw, T, self.scene, find_bucket=False,
                             baselines=False)


# -- the command -------------------------------------------------------------------------------

def track_benchmark(args: TrackBenchmarkArgs) -> dict[str, Any]:
    """Run the tracker over the dataset; write ``report.md``, ``metrics.json``, ``episodes.jsonl``,
    ``frames.jsonl`` and the plots to ``args.out``. Returns the metrics."""
    import torch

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
    episodes = index.episodes[:args.max_episodes] if args.max_episodes is not None else index.episodes
    if not episodes:
        raise UserError(f"{args.data}: no episodes to track")
    probe_out(args.out)  # before the first episode: an --out that cannot be written is refused now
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
    args.out.mkdir(parents=True, exist_ok=True)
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
