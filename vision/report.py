"""The benchmark's report: ``report.md``, error histograms, a table heat map, a worst-frames gallery."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from armstrike import pyplot
from vision.data import DatasetIndex, read_frame

__all__ = ["precision_line", "write_report"]

PALETTE = np.array([[30, 30, 30], [150, 110, 70], [200, 200, 200], [255, 120, 20], [40, 90, 220], [60, 200, 90]],
                   np.uint8)
"""Overlay colour per class id."""


def _plots(out: Path, records: list[dict], index: DatasetIndex, labels: dict[int, np.ndarray],
           gallery: int) -> list[str]:
    plt = pyplot()

    files = []
    table = [r for r in records if r["on_table"] and r["ball_found"] and r["visible"] >= 0.5]
    fig, axes = plt.subplots(1, 3, figsize=(15, 4))
    for m in ("unet_hough", "unet_refined", "gt_hough", "gt_moments"):
        e = np.array([r[f"ball_px_{m}"] for r in table])
        axes[0].hist(e[np.isfinite(e)], bins=60, range=(0, 1.5), histtype="step", label=m)
        e = np.array([r[f"ball_mm_{m}"] for r in table])
        axes[1].hist(e[np.isfinite(e)], bins=60, range=(0, 6), histtype="step", label=m)
    for m in ("unet_bbox", "unet_fit", "gt_bbox", "gt_fit"):
        e = np.array([r[f"bucket_mm_{m}"] for r in records if r["bucket_found"]])
        axes[2].hist(e[np.isfinite(e)], bins=60, range=(0, 12), histtype="step", label=m)
    axes[0].set(title="ball: pixel error", xlabel="px", ylabel="frames")
    axes[1].set(title="ball: world error (on the table)", xlabel="mm")
    axes[2].set(title="bucket rim centre: world error", xlabel="mm")
    for ax in axes:
        ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(out / "error_histograms.png", dpi=90)
    plt.close(fig)
    files.append("error_histograms.png")

    if table:
        xy = np.array([r["ball_xy_gt"] for r in table])
        err = np.array([r["ball_mm_unet_refined"] for r in table])
        xb, yb = np.linspace(0.5, 0.9, 9), np.linspace(-0.2, 0.2, 9)
        sums, _, _ = np.histogram2d(xy[:, 0], xy[:, 1], bins=[xb, yb], weights=np.nan_to_num(err))
        counts, _, _ = np.histogram2d(xy[:, 0], xy[:, 1], bins=[xb, yb])
        with np.errstate(invalid="ignore"):
            mean = sums / counts
        fig, ax = plt.subplots(figsize=(6, 5))
        im = ax.imshow(mean, origin="lower", extent=[yb[0], yb[-1], xb[0], xb[-1]], cmap="viridis")
        ax.set(title="ball world error (mm, mean per cell), UNet + refinement", xlabel="y (m)", ylabel="x (m)")
        fig.colorbar(im, ax=ax)
        fig.tight_layout()
        fig.savefig(out / "error_heatmap.png", dpi=90)
        plt.close(fig)
        files.append("error_heatmap.png")

    worst = sorted((r for r in records if r["visible"] >= 0.5 and r["in_view"]),
                   key=lambda r: -np.nan_to_num(r["ball_px_unet_refined"], nan=1e9))[:gallery]
    if worst:
        cols = min(4, len(worst))
        rows = -(-len(worst) // cols)
        fig, axes = plt.subplots(rows, cols, figsize=(4 * cols, 4.3 * rows), squeeze=False)
        for ax in axes.ravel():
            ax.axis("off")
        for ax, r in zip(axes.ravel(), worst, strict=False):
            rgb, _ = read_frame(index, r["index"])
            lab = labels.get(r["index"])
            over = rgb if lab is None else (0.6 * rgb + 0.4 * PALETTE[lab]).astype(np.uint8)
            ax.imshow(over)
            ax.plot(*r["ball_uv_gt"], "g+", ms=12, mew=2, label="truth")
            if r["ball_found"]:
                ax.plot(*r["ball_uv_pred"], "rx", ms=10, mew=2, label="detector")
            err = (f"error {r['ball_px_unet_refined']:.2f} px / {r['ball_mm_unet_refined']:.1f} mm"
                   if r["ball_found"] else "ball not found")
            ax.set_title(f"#{r['index']} {r['mode']}, visible {r['visible']:.2f}\n{err}", fontsize=9)
        axes.ravel()[0].legend(fontsize=7, loc="lower left")
        fig.tight_layout()
        fig.savefig(out / "worst_frames.png", dpi=80)
        plt.close(fig)
        files.append("worst_frames.png")
    return files


def _fmt(x: float, digits: int = 3) -> str:
    return "n/a" if not np.isfinite(x) else f"{x:.{digits}f}"


def write_report(out: Path, metrics: dict[str, Any], records: list[dict], index: DatasetIndex,
                 labels: dict[int, np.ndarray], gallery: int) -> None:
    """Write ``out/report.md`` and its plots from the benchmark's ``metrics`` and per-frame ``records``."""
    files = _plots(out, records, index, labels, gallery)
    bd, kd = metrics["ball_detection"], metrics["bucket_detection"]
    lines = [
        "# vision benchmark", "",
        f"checkpoint `{metrics['checkpoint']}`, test set `{metrics['data']}` ({metrics['frames']} frames), "
        f"device {metrics['device']}, {metrics['torch_threads']} torch threads.", "",
        precision_line(metrics), "",
        "## Segmentation (IoU)", "",
        "| " + " | ".join(metrics["iou"]) + " | mIoU |", "|" + " --- |" * (len(metrics["iou"]) + 1),
        "| " + " | ".join(_fmt(v, 4) for v in metrics["iou"].values()) + f" | {_fmt(metrics['miou'], 4)} |",
        "", "## Detection", "",
        f"- ball found in {_fmt(100 * bd['found_rate'], 2)} % of the {bd['frames_should_find']} frames "
        f"where at least half of it is visible; {bd['partial_flagged']} of them flagged partial",
        f"- false ball detections: {bd['false_detections_absent']} of {bd['frames_ball_absent']} frames "
        f"without a visible ball; {bd['wrong_blob_detections']} detections more than 12 px off",
        f"- bucket found in {_fmt(100 * kd['found_rate'], 2)} % of {kd['frames_should_find']} frames; "
        f"{kd['false_detections']} false detections", "",
        "## Ball centre error", "",
        f"Frames with the ball on the table and at least half visible, found: "
        f"{metrics['subsets']['found']} of {metrics['subsets']['ball_on_table_and_half_visible']}. "
        "World error is horizontal (x, y), against the true centre, using each frame's camera.", "",
        "| method | px median | px p95 | px max | mm median | mm p95 | mm max |",
        "| --- | --- | --- | --- | --- | --- | --- |",
    ]
    for m, e in metrics["ball_error_on_table"].items():
        px, mm = e["px"], e["mm"]
        lines.append(f"| {m} | {_fmt(px['median'])} | {_fmt(px['p95'])} | {_fmt(px['max'])} | "
                     f"{_fmt(mm['median'], 2)} | {_fmt(mm['p95'], 2)} | {_fmt(mm['max'], 2)} |")
    w, p = metrics["ball_error_unet_refined_whole_mm"], metrics["ball_error_unet_refined_partial_mm"]
    lines += ["", f"unet_refined on whole balls: median {_fmt(w['median'], 2)} mm, p95 {_fmt(w['p95'], 2)} mm "
              f"({w['n']} frames); on partly hidden (flagged) balls: median {_fmt(p['median'], 2)} mm, "
              f"p95 {_fmt(p['p95'], 2)} mm ({p['n']} frames).", "",
              "## Bucket rim-centre error (mm)", "", "| method | median | p95 | max |", "| --- | --- | --- | --- |"]
    for m, e in metrics["bucket_error"].items():
        lines.append(f"| {m} | {_fmt(e['mm']['median'], 2)} | {_fmt(e['mm']['p95'], 2)} | {_fmt(e['mm']['max'], 2)} |")
    if "latency" in metrics:
        lines += ["", "## Latency of `Detector.detect_batch` (segmentation + geometry)", "",
                  "| setting | median ms/frame | p90 ms/frame |", "| --- | --- | --- |"]
        for k, v in metrics["latency"].items():
            lines.append(f"| {k} | {_fmt(v['median_ms_per_frame'], 2)} | {_fmt(v['p90_ms_per_frame'], 2)} |")
    if "posts" in metrics:
        lines += ["", "## Obstacle posts", "",
                  "Each true post against the nearest post found within 20 mm (`vision.post_fit`: the top "
                  "disc's centre and radius at the posts' height).", "",
                  "| from | posts | found | false posts | position mm median | p95 | max | radius error mm "
                  "median | p95 of abs |", "| --- | --- | --- | --- | --- | --- | --- | --- | --- |"]
        for m, s in metrics["posts"].items():
            lines.append(f"| {m} | {s['posts']} | {_fmt(100 * s['found_rate'], 1)} % | {s['false_posts']} | "
                         f"{_fmt(s['position_mm']['median'], 2)} | {_fmt(s['position_mm']['p95'], 2)} | "
                         f"{_fmt(s['position_mm']['max'], 2)} | {_fmt(s['radius_mm']['median'], 2)} | "
                         f"{_fmt(s['radius_abs_mm']['p95'], 2)} |")
    lines += ["", "## Plots", ""] + [f"![{f}]({f})" for f in files]
    (out / "report.md").write_text("\n".join(lines) + "\n")


def precision_line(metrics: dict) -> str:
    """Which CPU, kernels and precision the figures ran with (older metrics lack them)."""
    p = metrics.get("precision")
    if not p:
        return "precision: not recorded"
    bf16 = "native" if p["bf16_native"] else "emulated (the detector runs fp32 here)"
    return (f"CPU {metrics.get('cpu_model', '?')}: ATen kernels {p['aten_cpu_capability']}, oneDNN ISA "
            f"{p['onednn_max_cpu_isa']}, bf16 {bf16}; detection ran in "
            f"{'bf16' if metrics.get('bf16_supported') else 'fp32'}.")
