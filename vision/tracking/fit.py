"""``python -m vision fit-tracker``: the tracker's measurement noise fitted to a detector.

:class:`vision.tracking.types.TrackerConfig`'s noise defaults describe ground-truth masks
(silhouette centre 0.10 px, equal-area radius 0.08 px, the rendered silhouette 4.4 %
smaller than the model sphere). A network's masks are noisier and may be biased: a ball
mask one pixel wider reads as a ball nearer the camera, which on the table the height
prior absorbs but in the air becomes height. This fits the measurement figures to a
detector's residuals against the true masks of the same frames, on sequences it was not
trained on, and writes them to the checkpoint's ``tracker.json``; :meth:`Detector.load`
reads it (:mod:`vision.tracking.noise`, ``Detector.tracker_noise``) and ``track-benchmark`` and rl's tracker mode use it.

The fit, over frames where both find the ball and at least half of it shows (``ball_partial``
from the true masks splits whole from partly hidden balls):

- ``radius_px_scale``: the truth's scale times the median of detector over true
  equal-area radius (whole balls);
- ``sigma_r_px``: the truth's and the robust spread (1.4826 MAD) of the radius residual
  after that scale, added in quadrature;
- ``sigma_uv_px`` and ``sigma_uv_partial_px``: likewise for the silhouette centre, whole
  and partly hidden balls (both axes pooled);
- ``radius_flight_sigma_m``: the error of the radius the table's frames give, which the
  tracker carries into the flight. A detector's error there is mostly one bias per episode
  (its shadow, the table's colour: runs/aim/vision_seq sees some resting balls 10-15 % off,
  a pixel's quantisation of true masks gives 0.3 mm), which no number of frames averages
  out: the truth's value and the robust spread over episodes of the median detector over
  true radius of the whole balls on the table (after the scale), times the ball's radius,
  added in quadrature.
"""

from __future__ import annotations

import dataclasses
import json
from typing import Any

import numpy as np

from armstrike import UserError, atomic_write, progress
from vision.checkpoint import resolve_checkpoint
from vision.config import FitTrackerArgs
from vision.detector import Detector, analyse_frame
from vision.sequences import read_episode_frames, read_sequences
from vision.tracking.noise import FIELDS, TRACKER_NOISE_FORMAT, TRACKER_NOISE_NAME
from vision.tracking.types import TrackerConfig

__all__ = ["fit_noise", "fit_tracker"]


def _robust_sigma(x: np.ndarray) -> float:
    x = np.asarray(x, float).ravel()
    x = x[np.isfinite(x)]
    return float(1.4826 * np.median(np.abs(x - np.median(x)))) if x.size else float("nan")


def fit_noise(det_uv: np.ndarray, true_uv: np.ndarray, det_r: np.ndarray, true_r: np.ndarray,
              partial: np.ndarray, base: TrackerConfig | None = None, episode: np.ndarray | None = None,
              on_table: np.ndarray | None = None, radius_m: np.ndarray | None = None) -> dict[str, Any]:
    """The noise fields from paired measurements (``N`` frames where both found the ball).

    Args:
        det_uv, true_uv: ``(N, 2)`` silhouette centres of the detector's and the true masks, px.
        det_r, true_r: ``(N,)`` equal-area radii, px.
        partial: ``(N,)`` the true mask's ball is partly hidden.
        base: the truth's noise (default :class:`TrackerConfig`), added in quadrature.
        episode, on_table, radius_m: ``(N,)`` each frame's episode, whether the ball is on the
            table (resting or rolling) and its true radius (metres); without them
            ``radius_flight_sigma_m`` keeps ``base``'s value.

    Returns:
        ``{"fields": {name: value}, "residuals": {...}}``; a figure without enough frames
        (fewer than 20; episodes with 5 whole table frames: fewer than 10) keeps ``base``'s value.
    """
    base = base or TrackerConfig()
    whole = ~np.asarray(partial, bool)
    fields = {k: float(getattr(base, k)) for k in FIELDS}
    duv = np.asarray(det_uv, float) - np.asarray(true_uv, float)
    residuals: dict[str, Any] = {"frames_whole": int(whole.sum()), "frames_partial": int((~whole).sum())}
    if whole.sum() >= 20:
        ratio = float(np.median(det_r[whole] / true_r[whole]))
        fields["radius_px_scale"] = float(base.radius_px_scale * ratio)
        spread_r = _robust_sigma(det_r[whole] - ratio * true_r[whole])
        fields["sigma_r_px"] = float(np.hypot(base.sigma_r_px, spread_r))
        spread_uv = _robust_sigma(duv[whole])
        fields["sigma_uv_px"] = float(np.hypot(base.sigma_uv_px, spread_uv))
        residuals |= {"radius_ratio_median": ratio, "radius_residual_sigma_px": spread_r,
                      "uv_residual_sigma_px": spread_uv,
                      "uv_residual_median_px": [float(v) for v in np.median(duv[whole], axis=0)]}
        if episode is not None and on_table is not None and radius_m is not None:
            table = whole & np.asarray(on_table, bool)
            episode, radius_m = np.asarray(episode), np.asarray(radius_m, float)
            errs = [np.median(det_r[m] / true_r[m] / ratio - 1) * radius_m[m][0]
                    for m in (table & (episode == e) for e in np.unique(episode[table])) if m.sum() >= 5]
            if len(errs) >= 10:
                spread_R = _robust_sigma(np.array(errs))
                fields["radius_flight_sigma_m"] = float(np.hypot(base.radius_flight_sigma_m, spread_R))
                residuals |= {"table_radius_episodes": len(errs), "table_radius_sigma_m": spread_R}
    if (~whole).sum() >= 20:
        spread_p = _robust_sigma(duv[~whole])
        fields["sigma_uv_partial_px"] = float(max(base.sigma_uv_partial_px, np.hypot(base.sigma_uv_px, spread_p)))
        residuals["uv_residual_partial_sigma_px"] = spread_p
    return {"fields": fields, "residuals": residuals}


def fit_tracker(args: FitTrackerArgs) -> dict[str, Any]:
    """Segment every ``--stride``-th frame of the sequences, pair the detector's ball with the
    true masks', fit (:func:`fit_noise`) and write the checkpoint's ``tracker.json``."""
    import torch

    if args.threads:
        torch.set_num_threads(args.threads)
    folder = resolve_checkpoint(args.checkpoint)
    detector = Detector.load(folder, device=args.device, tracker_noise=False)  # it is rewritten here
    index = read_sequences(args.data)
    if detector.frame_size != (index.resolution, index.resolution):
        raise UserError(f"{args.data}: {index.resolution} px frames, the checkpoint's are {detector.frame_size}")
    episodes = index.episodes[:args.max_episodes] if args.max_episodes is not None else index.episodes
    rows: dict[str, list[Any]] = {"duv": [], "tuv": [], "dr": [], "tr": [], "partial": [], "episode": [],
                                  "on_table": [], "radius_m": []}
    seen = missed = 0
    for ep in progress(episodes, desc="fit-tracker", unit="episode"):
        rgbs, masks = read_episode_frames(index, ep)
        keep = [i for i in range(0, len(ep), args.stride)
                if ep.frames[i]["ball_in_view"] and ep.frames[i]["ball_visible_fraction"] >= 0.5]
        if not keep:
            continue
        K, T = ep.array("K")[keep], ep.array("T_cam_world")[keep]
        found = detector.analyse_batch(rgbs[keep], K, T)
        for k, (j, a) in enumerate(zip(keep, found, strict=True)):
            truth = analyse_frame(masks[j], None, K[k], T[k], detector.config).detection
            if not truth.ball_found:
                continue
            seen += 1
            d = a.detection
            if not d.ball_found:
                missed += 1
                continue
            rows["duv"].append(d.ball_uv_silhouette_px)
            rows["tuv"].append(truth.ball_uv_silhouette_px)
            rows["dr"].append(np.sqrt(d.ball_area_px / np.pi))
            rows["tr"].append(np.sqrt(truth.ball_area_px / np.pi))
            rows["partial"].append(truth.ball_partial)
            rows["episode"].append(ep.index)
            rows["on_table"].append(ep.frames[j]["phase_physical"] in ("resting", "rolling"))
            rows["radius_m"].append(float(ep.record["ball_radius_m"]))
    if len(rows["dr"]) < 20:
        raise UserError(f"{args.data}: only {len(rows['dr'])} frames where both found the ball: use more episodes")
    fit = fit_noise(*(np.asarray(rows[k], float) for k in ("duv", "tuv", "dr", "tr")), np.asarray(rows["partial"], bool),
                    episode=np.asarray(rows["episode"]), on_table=np.asarray(rows["on_table"], bool),
                    radius_m=np.asarray(rows["radius_m"], float))
    doc = {"format": TRACKER_NOISE_FORMAT, "format_version": 1, "fields": fit["fields"],
           "residuals": fit["residuals"] | {"frames_with_true_ball": seen, "detector_missed": missed},
           "data": str(args.data), "dataset_manifest_sha256": index.manifest_sha256,
           "episodes": len(episodes), "stride": args.stride,
           "truth_defaults": {k: getattr(TrackerConfig(), k) for k in FIELDS},
           "tracker_config_fields": [f.name for f in dataclasses.fields(TrackerConfig)]}
    atomic_write(folder / TRACKER_NOISE_NAME, json.dumps(doc, indent=1) + "\n")
    return doc | {"path": str(folder / TRACKER_NOISE_NAME)}
