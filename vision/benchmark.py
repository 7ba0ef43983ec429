"""``python -m vision benchmark``: accuracy, detection, pixel/world error per method, latency.

Methods compared (ball): ``unet_hough`` (the paper: UNet mask + ``cv2.HoughCircles``),
``unet_refined`` (UNet ball probability moments / edge fit, perspective-corrected:
what :class:`Detector` returns), ``gt_hough`` and ``gt_moments`` (the ground-truth
mask through the same geometry: the geometry's own error). Bucket: ``bbox``
(bounding-box midpoint, the paper) and ``fit`` (rim-centre box fit, returned).
"""

from __future__ import annotations

import json
import logging
import time
from typing import Any

import numpy as np
import torch

from armstrike import UserError, cpu_model, probe_out, progress
from vision.config import BenchmarkArgs
from vision.data import CLASS_NAMES, read_dataset, read_frame
from vision.detector import Detector, FrameAnalysis, analyse_frame
from vision.metrics import IoUAccumulator
from vision.model import bf16_supported, precision_report
from vision.post_fit import post_errors
from vision.report import write_report

__all__ = ["accuracy_records", "benchmark", "error_stats", "latency", "summarise"]

log = logging.getLogger(__name__)
BALL_METHODS = ("unet_hough", "unet_refined", "gt_hough", "gt_moments")
BUCKET_METHODS = ("unet_bbox", "unet_fit", "gt_bbox", "gt_fit")


def error_stats(errors: np.ndarray) -> dict[str, float]:
    """Median, p95, max, mean and count of finite ``errors``."""
    e = np.asarray(errors, float)
    e = e[np.isfinite(e)]
    if e.size == 0:
        return {"n": 0, "median": float("nan"), "p95": float("nan"), "max": float("nan"), "mean": float("nan")}
    return {"n": int(e.size), "median": float(np.median(e)), "p95": float(np.percentile(e, 95)),
            "max": float(e.max()), "mean": float(e.mean())}


def _ball_methods(unet: FrameAnalysis, gt: FrameAnalysis) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """Per method: (uv of the sphere centre, world xyz)."""
    return {
        "unet_hough": (unet.ball_uv_hough_centre, unet.ball_xyz_hough),
        "unet_refined": (unet.detection.ball_uv_px, unet.detection.ball_xyz_world),
        "gt_hough": (gt.ball_uv_hough_centre, gt.ball_xyz_hough),
        "gt_moments": (gt.detection.ball_uv_px, gt.detection.ball_xyz_world),
    }


def _bucket_methods(unet: FrameAnalysis, gt: FrameAnalysis) -> dict[str, np.ndarray]:
    return {"unet_bbox": unet.bucket_xyz_bbox, "unet_fit": unet.detection.bucket_xyz_world,
            "gt_bbox": gt.bucket_xyz_bbox, "gt_fit": gt.detection.bucket_xyz_world}


def _record(meta: dict, unet: FrameAnalysis, gt: FrameAnalysis, table_top_z: float) -> dict[str, Any]:
    ball_gt_uv, ball_gt = np.asarray(meta["ball_uv_px"]), np.asarray(meta["ball_xyz_world"])
    rim_gt = np.asarray(meta["bucket_rim_xyz_world"])
    on_plane = abs(ball_gt[2] - (table_top_z + meta["ball_radius_m"])) < 1e-3  # resting on the table
    rec: dict[str, Any] = {
        "index": meta["index"], "mode": meta["randomization"].get("ball_mode", "?"),
        "visible": float(meta["ball_visible_fraction"]), "in_view": bool(meta.get("ball_in_view", True)),
        "ball_pixels": int(meta.get("ball_pixels", 0)), "on_table": bool(on_plane),
        "bucket_pixels": int(meta["class_pixels"][CLASS_NAMES.index("bucket")]),
        "ball_found": unet.detection.ball_found, "ball_partial": unet.detection.ball_partial,
        "bucket_found": unet.detection.bucket_found,
        "ball_xy_gt": ball_gt[:2].tolist(), "ball_uv_gt": ball_gt_uv.tolist(),
    }
    for name, (uv, xyz) in _ball_methods(unet, gt).items():
        rec[f"ball_px_{name}"] = float(np.linalg.norm(uv - ball_gt_uv))
        rec[f"ball_mm_{name}"] = float(1000 * np.linalg.norm(xyz[:2] - ball_gt[:2]))
    for name, xyz in _bucket_methods(unet, gt).items():
        rec[f"bucket_mm_{name}"] = float(1000 * np.linalg.norm(xyz[:2] - rim_gt[:2]))
    rec["ball_uv_pred"] = unet.detection.ball_uv_px.tolist()
    return rec


def _time_batches(detector: Detector, frame: np.ndarray, batch: int, repeats: int) -> dict[str, float]:
    frames = np.repeat(frame[None], batch, axis=0)
    for _ in range(3):
        detector.detect_batch(frames)
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        detector.detect_batch(frames)
        times.append((time.perf_counter() - t0) * 1000 / batch)
    return {"median_ms_per_frame": float(np.median(times)), "p90_ms_per_frame": float(np.percentile(times, 90))}


def latency(detector: Detector, frame: np.ndarray, repeats: int,
            onnx: Detector | None = None) -> dict[str, dict[str, float]]:
    """Milliseconds per frame of ``detect_batch`` (segmentation + geometry) at batch 1 and 8:
    torch in fp32, in bf16 where the device runs it natively (emulated bf16 is no setting
    anyone would pick, so it is not timed), and ONNX Runtime (fp32) when ``onnx`` is given."""
    out: dict[str, dict[str, float]] = {}
    saved = detector.bf16
    try:
        for bf16 in (False, True) if bf16_supported(detector.device) else (False,):
            detector.bf16 = bf16
            for batch in (1, 8):
                out[f"{'bf16' if bf16 else 'fp32'}_batch{batch}"] = _time_batches(detector, frame, batch, repeats)
    finally:
        detector.bf16 = saved
    if onnx is not None:
        for batch in (1, 8):
            out[f"onnxruntime_batch{batch}"] = _time_batches(onnx, frame, batch, repeats)
    return out


def _post_summary(records: list[dict], method: str) -> dict[str, Any]:
    """The posts' detection over the frames: found rate, false posts, position and radius errors."""
    true = sum(r["posts_true"] for r in records)
    matched = [e for r in records for e in r[f"posts_{method}"]]
    return {"posts": true, "found_rate": len(matched) / true if true else float("nan"),
            "false_posts": int(sum(r[f"posts_false_{method}"] for r in records)),
            "position_mm": error_stats([e[0] for e in matched]),
            "radius_mm": error_stats([e[1] for e in matched]),
            "radius_abs_mm": error_stats([abs(e[1]) for e in matched])}


def summarise(records: list[dict], visible_fraction: float = 0.5) -> dict[str, Any]:
    def sel(cond) -> list[dict]:
        return [r for r in records if cond(r)]

    should = sel(lambda r: r["in_view"] and r["visible"] >= visible_fraction)
    absent = sel(lambda r: r["ball_pixels"] == 0)
    evaluated = [r for r in should if r["on_table"]]
    radius_px = 6.0
    wrong = [r for r in should if r["ball_found"] and r["ball_px_unet_refined"] > 2 * radius_px]
    ball_det = {
        "frames_should_find": len(should),
        "found_rate": float(np.mean([r["ball_found"] for r in should])) if should else float("nan"),
        "frames_ball_absent": len(absent),
        "false_detections_absent": int(sum(r["ball_found"] for r in absent)),
        "wrong_blob_detections": len(wrong),
        "partial_flagged": int(sum(r["ball_partial"] for r in should)),
    }
    bucket_should = sel(lambda r: r["bucket_pixels"] >= 50)
    bucket_det = {
        "frames_should_find": len(bucket_should),
        "found_rate": float(np.mean([r["bucket_found"] for r in bucket_should])) if bucket_should else float("nan"),
        "false_detections": int(sum(r["bucket_found"] for r in records if r["bucket_pixels"] == 0)),
    }
    found = [r for r in evaluated if r["ball_found"]]
    # each method over the frames where it found a ball (NaN errors are dropped)
    ball_err = {m: {"px": error_stats([r[f"ball_px_{m}"] for r in evaluated]),
                    "mm": error_stats([r[f"ball_mm_{m}"] for r in evaluated])} for m in BALL_METHODS}
    ball_err_all = {m: {"px": error_stats([r[f"ball_px_{m}"] for r in should])}
                    for m in BALL_METHODS}
    whole = [r for r in found if not r["ball_partial"]]
    partial = [r for r in found if r["ball_partial"]]
    bucket_err = {m: {"mm": error_stats([r[f"bucket_mm_{m}"] for r in bucket_should])} for m in BUCKET_METHODS}
    return {
        "ball_detection": ball_det, "bucket_detection": bucket_det,
        "ball_error_on_table": ball_err, "ball_error_all_modes_px": ball_err_all,
        "ball_error_unet_refined_whole_mm": error_stats([r["ball_mm_unet_refined"] for r in whole]),
        "ball_error_unet_refined_partial_mm": error_stats([r["ball_mm_unet_refined"] for r in partial]),
        "bucket_error": bucket_err,
        **({"posts": {m: _post_summary(records, m) for m in ("unet", "gt_mask")}}
           if any(r["posts_true"] for r in records) else {}),
        "subsets": {"ball_on_table_and_half_visible": len(evaluated), "found": len(found)},
    }


def _scene(detector: Detector, index: Any) -> dict[str, Any]:
    """The planes and sizes the geometry reads: the detector's, with the true masks' posts for
    a network that has no post class."""
    scene = detector.config
    posts = index.manifest["config"]["scene"].get("obstacles")
    if posts and "obstacle_top_z_world" not in scene:
        scene = scene | {"obstacle_top_z_world": index.manifest["config"]["scene"]["table"]["top_z"]
                         + posts["height_m"]}
    return scene


def accuracy_records(detector: Detector, index: Any, n: int, batch_size: int,
                     acc: IoUAccumulator | None = None) -> tuple[list[dict[str, Any]], dict[int, np.ndarray]]:
    """The first ``n`` frames of a dataset through ``detector`` and through their true masks,
    each with its own camera: one record per frame (every method's errors), and each frame's
    labels by index. ``acc``, if given, accumulates the labels' IoU."""
    records, keep = [], {}
    scene = _scene(detector, index)
    posts = index.manifest["config"]["scene"].get("obstacles")
    radii = posts["radii_m"] if posts else ()
    for s in progress(range(0, n, batch_size), desc=f"benchmark ({detector.backend})"):
        ids = list(range(s, min(s + batch_size, n)))
        frames = [read_frame(index, i) for i in ids]
        rgbs = np.stack([f[0] for f in frames])
        masks = np.stack([f[1] for f in frames])
        labels, prob = detector.segment(rgbs)
        if acc is not None:
            acc.update(torch.from_numpy(labels), torch.from_numpy(masks))
        for j, i in enumerate(ids):
            meta = index.frames[i]
            K, T = np.asarray(meta["K"]), np.asarray(meta["T_cam_world"])
            unet = analyse_frame(labels[j], prob[j], K, T, scene)
            gt = analyse_frame(masks[j], None, K, T, scene)
            rec = _record(meta, unet, gt, scene["ball_centre_z_world"] - scene["ball_radius_m"])
            truth = [(x, y, radii[k]) for x, y, k in meta["randomization"].get("obstacles", ())]
            for name, analysis in (("unet", unet), ("gt_mask", gt)):
                rec[f"posts_{name}"], rec[f"posts_false_{name}"] = post_errors(analysis.detection.obstacles, truth)
            rec["posts_true"] = len(truth)
            records.append(rec)
            keep[i] = labels[j]
    return records, keep


def benchmark(args: BenchmarkArgs) -> dict[str, Any]:
    """Run the benchmark and write ``report.md``, ``metrics.json`` and plots to ``args.out``."""
    if args.threads:
        torch.set_num_threads(args.threads)
    detector = Detector.load(args.checkpoint, device=args.device)
    index = read_dataset(args.data)
    frame_size = (detector.config["camera"]["width"], detector.config["camera"]["height"])
    if (index.resolution, index.resolution) != tuple(frame_size):
        raise UserError(f"{args.data}: {index.resolution} px frames, but the checkpoint's input size is "
                        f"{frame_size[0]}x{frame_size[1]}: benchmark on a dataset of that resolution")
    probe_out(args.out)  # before the first frame: an --out that cannot be written is refused now
    n = len(index) if args.max_frames is None else min(args.max_frames, len(index))
    names = max(detector.class_names, index.class_names, key=len)  # both lead with the same five
    acc = IoUAccumulator(len(names))
    records, keep = accuracy_records(detector, index, n, args.batch_size, acc)
    iou = acc.per_class_iou()
    metrics: dict[str, Any] = {
        "checkpoint": str(args.checkpoint), "data": str(args.data), "frames": n,
        "dataset_manifest_sha256": index.manifest_sha256,
        "iou": dict(zip(names, map(float, iou), strict=True)), "miou": float(iou.mean()),
        **summarise(records, args.visible_fraction),
        "device": str(detector.device), "bf16_supported": detector.bf16,
        "torch_threads": torch.get_num_threads(), "precision": precision_report(detector.device),
        "cpu_model": cpu_model(),
    }
    if args.latency:
        onnx = None
        if args.latency_onnx and detector.device.type == "cpu":
            onnx = Detector.load(args.checkpoint, device="cpu", backend="onnxruntime", threads=args.threads)
        metrics["latency"] = latency(detector, read_frame(index, 0)[0], args.latency_repeats, onnx)
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "metrics.json").write_text(json.dumps(metrics, indent=1) + "\n")
    (args.out / "frames.jsonl").write_text("".join(json.dumps(r) + "\n" for r in records))
    write_report(args.out, metrics, records, index, keep, args.gallery)
    return metrics
