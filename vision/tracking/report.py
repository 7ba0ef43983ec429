"""The track benchmark's report: ``report.md``, trajectories (tracked vs true), error vs time,
and a gallery of the worst episodes (see :mod:`vision.tracking.benchmark`)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from armstrike import pyplot
from kinematics.camera import PinholeCamera
from vision.data import read_frame_files
from vision.sequences import OUTCOMES, SequenceIndex
from vision.tracking.episode import EpisodeTrack

__all__ = ["write_track_report"]

PHASE_COLOURS = {"resting": "tab:green", "rolling": "tab:olive", "airborne": "tab:red",
                 "in_bucket": "tab:blue", "off_table": "tab:gray", "hidden": "tab:purple"}
TARGET_LABELS = {
    "table_median_mm": "3-D error on the table (resting + rolling), median, mm",
    "table_p95_mm": "3-D error on the table, p95, mm",
    "airborne_median_mm": "3-D error airborne, median, mm",
    "airborne_p95_mm": "3-D error airborne, p95, mm",
    "rolling_velocity_median_mmps": "velocity error while rolling, median, mm/s",
    "outcome_agreement": "judged outcome agrees with the episode's",
    "never_lost": "episodes never lost",
    "fast_rolling_median_mm": "3-D error rolling at 0.8-1.2 m/s, median, mm (the blur target: with --exposure-s 0.008)",
}


def _window_line(window: dict[str, Any] | None) -> list[str]:
    if not window or not window.get("px"):
        return []
    net = f"the windows segmented by `{window['checkpoint']}`" if window.get("checkpoint") else "the same network"
    return [f"The fast path: once locked, a {window['px']} px window around the predicted ball "
            f"({100 * window['windowed_share']:.1f} % of frames), {net}; the full frame otherwise.", ""]


def _fmt(x: float, digits: int = 2) -> str:
    return "n/a" if x is None or not np.isfinite(x) else f"{x:.{digits}f}"


def _fmt_target(key: str, x: float) -> str:
    return f"{_fmt(100 * x, 1)} %" if key in ("outcome_agreement", "never_lost") else _fmt(x)


def _examples(tracks: list[EpisodeTrack]) -> list[EpisodeTrack]:
    """One episode per outcome, where present (the first of each)."""
    return [next(t for t in tracks if t.outcome == o) for o in OUTCOMES if any(t.outcome == o for t in tracks)]


def _scene_outline(ax_xy, ax_xz, t: EpisodeTrack, cfg: dict[str, Any]) -> None:
    """Table edge and top, the bucket's inner box (at the centre given to the tracker and the true one)."""
    x0, x1 = cfg["table_x_range_m"]
    top, rim, floor, half = cfg["table_top_z"], cfg["bucket_rim_z"], cfg["bucket_floor_z"], cfg["bucket_inner_half_extent_m"]
    ax_xy.axvline(x1, color="k", lw=0.6, ls=":")
    ax_xz.plot([x0, x1], [top, top], color="sienna", lw=1.5)
    ax_xz.plot([x1, x1], [top, top - 0.04], color="sienna", lw=1.5)
    from matplotlib.patches import Rectangle

    bx, by = t.bucket_true_xy
    ax_xy.add_patch(Rectangle((bx - half, by - half), 2 * half, 2 * half, fill=False, color="tab:blue", lw=1))
    ax_xz.plot([bx - half, bx - half, bx + half, bx + half], [rim, floor, floor, rim], color="tab:blue", lw=1)


def _trajectory(ax_xy, ax_xz, t: EpisodeTrack, cfg: dict[str, Any], legend: bool) -> None:
    """True path (line) and the tracker's per-frame estimates (found: dots; predicted: crosses)."""
    _scene_outline(ax_xy, ax_xz, t, cfg)
    for ax, j in ((ax_xy, 1), (ax_xz, 2)):
        ax.plot(t.xyz_true[:, 0], t.xyz_true[:, j], "k-", lw=1.2, label="true")
        ax.plot(t.xyz_plane[:, 0], t.xyz_plane[:, j], ".", color="0.65", ms=2, label="per-frame (table plane)")
        f, p = t.found & t.has_state, t.predicted & t.has_state
        ax.plot(t.xyz[f, 0], t.xyz[f, j], ".", color="tab:red", ms=3, label="tracked (measured)")
        ax.plot(t.xyz[p, 0], t.xyz[p, j], "x", color="tab:orange", ms=4, label="tracked (predicted)")
    ax_xy.set(xlabel="x (m)", ylabel="y (m)", aspect="equal")
    ax_xz.set(xlabel="x (m)", ylabel="z (m)", aspect="equal")
    if legend:
        ax_xz.legend(fontsize=6, loc="lower left")


def _title(t: EpisodeTrack) -> str:
    err = t.error_mm
    mx = _fmt(float(np.nanmax(err)), 1) if np.isfinite(err).any() else "n/a"
    return (f"episode {t.episode}: {t.outcome}, judged {t.judged}{'' if t.judged == t.outcome else ' (WRONG)'}"
            f"{', LOST' if t.lost else ''}; max error {mx} mm")


def _plots(out: Path, metrics: dict[str, Any], tracks: list[EpisodeTrack], index: SequenceIndex,
           gallery: int) -> list[str]:
    plt = pyplot()

    cfg, files = metrics["tracker_config"], []
    examples = _examples(tracks)
    fig, axes = plt.subplots(len(examples), 2, figsize=(12, 3.6 * len(examples)), squeeze=False)
    for row, t in zip(axes, examples, strict=True):
        _trajectory(row[0], row[1], t, cfg, legend=row is axes[0])
        row[0].set_title(_title(t) + "\ntop view (x-y)", fontsize=9)
        row[1].set_title("side view (x-z)", fontsize=9)
    fig.tight_layout()
    fig.savefig(out / "trajectories.png", dpi=90)
    plt.close(fig)
    files.append("trajectories.png")

    fig, axes = plt.subplots(len(examples), 1, figsize=(10, 2.8 * len(examples)), squeeze=False)
    for ax, t in zip(axes[:, 0], examples, strict=True):
        time_s = np.arange(len(t.phase)) / cfg["fps"]
        ax.semilogy(time_s, np.maximum(t.error_mm, 0.01), "r.-", lw=0.8, ms=3, label="tracker")
        plane = 1000 * np.linalg.norm(t.xyz_plane - t.xyz_true, axis=1)
        ax.semilogy(time_s, np.maximum(plane, 0.01), ".", color="0.6", ms=2, label="per-frame (table plane)")
        for k, ph in enumerate(t.phase):  # the true phase as a band along the bottom
            ax.axvspan(time_s[k] - 0.5 / cfg["fps"], time_s[k] + 0.5 / cfg["fps"], ymin=0, ymax=0.04,
                       color=PHASE_COLOURS.get(ph, "k"), lw=0)
        none = ~t.has_state
        ax.plot(time_s[none], np.full(none.sum(), 0.012), "|", color="k", ms=6, label="no state")
        ax.set(ylabel="3-D error (mm)", ylim=(0.01, 1000), title=_title(t))
        ax.title.set_fontsize(9)
        ax.grid(alpha=0.3, which="both")
    axes[0, 0].legend(fontsize=7, loc="upper left", ncol=3)
    axes[-1, 0].set_xlabel("time (s); band: true phase " + ", ".join(f"{k} {v[4:]}" for k, v in PHASE_COLOURS.items()))
    fig.tight_layout()
    fig.savefig(out / "error_vs_time.png", dpi=90)
    plt.close(fig)
    files.append("error_vs_time.png")

    worst = sorted((t for t in tracks if np.isfinite(t.error_mm).any()),
                   key=lambda t: -float(np.nanmax(t.error_mm)))[:gallery]
    if worst:
        fig, axes = plt.subplots(len(worst), 3, figsize=(15, 3.6 * len(worst)), squeeze=False)
        for row, t in zip(axes, worst, strict=True):
            _trajectory(row[0], row[1], t, cfg, legend=row is axes[0])
            k = int(np.nanargmax(t.error_mm))
            for ax in row[:2]:
                ax.plot(t.xyz_true[k, 0], t.xyz_true[k, 1 if ax is row[0] else 2], "go", mfc="none", ms=9)
                ax.plot(t.xyz[k, 0], t.xyz[k, 1 if ax is row[0] else 2], "ro", mfc="none", ms=9)
            row[0].set_title(_title(t), fontsize=9)
            _worst_frame(row[2], t, k, index)
        fig.tight_layout()
        fig.savefig(out / "worst.png", dpi=80)
        plt.close(fig)
        files.append("worst.png")
    return files


def _worst_frame(ax, t: EpisodeTrack, k: int, index: SequenceIndex) -> None:
    """The frame at the worst error, with the true (green) and tracked (red) centres and radii."""
    from matplotlib.patches import Circle

    meta = index.episodes[[e.index for e in index.episodes].index(t.episode)].frames[k]
    rgb, _ = read_frame_files(index.root, meta, index.resolution)
    cam = PinholeCamera(np.asarray(meta["K"], float), np.asarray(meta["T_cam_world"], float), *meta["image_size"])
    ax.imshow(rgb)
    for xyz, colour, label in ((t.xyz_true[k], "lime", "true"), (t.xyz[k], "red", "tracked")):
        uv = cam.project(xyz)
        r = cam.K[0, 0] * t.radius_true / max(cam.depth(xyz), 1e-6)
        ax.plot(*uv, "+", color=colour, ms=12, mew=1.5, label=label)
        ax.add_patch(Circle(uv, r, fill=False, color=colour, lw=0.8))
    ax.set_xlim(0, index.resolution)
    ax.set_ylim(index.resolution, 0)
    d = 1000 * (t.xyz[k] - t.xyz_true[k])
    ax.set_title(f"t={k} ({t.phase[k]}, tracker {t.regime[k]}{', predicted' if t.predicted[k] else ''}): "
                 f"error {_fmt(float(np.linalg.norm(d)), 1)} mm\n(dx, dy, dz) = ({d[0]:.1f}, {d[1]:.1f}, {d[2]:.1f}) mm",
                 fontsize=8)
    ax.legend(fontsize=6, loc="lower left")
    ax.axis("off")


def write_track_report(out: Path, metrics: dict[str, Any], tracks: list[EpisodeTrack], index: SequenceIndex,
                       gallery: int) -> None:
    """Write ``out/report.md`` and its plots from the track benchmark's ``metrics`` and ``tracks``."""
    files = _plots(out, metrics, tracks, index, gallery)
    cost = metrics["cost_ms_per_frame"]
    seg_key = next(k for k in cost if k.startswith(("segmentation", "geometry")))
    lines = [
        "# track benchmark", "",
        f"checkpoint `{metrics['checkpoint']}`, sequences `{metrics['data']}` ({metrics['episodes']} episodes, "
        f"{metrics['frames']} frames, exposure {1000 * metrics.get('exposure_s', 0.0):g} ms), device "
        f"{cost['device']}, {cost['torch_threads']} torch threads; measurement noise: "
        f"{metrics.get('tracker_noise', 'the true masks defaults')}.", "",
        *_window_line(metrics.get("window")),
        "## Targets (issue 11)", "", "| figure | target | this run | met |", "| --- | --- | --- | --- |",
    ]
    for key, v in metrics["targets"].items():
        lines.append(f"| {TARGET_LABELS[key]} | {v['op']} {_fmt_target(key, v['target'])} | "
                     f"{_fmt_target(key, v['value'])} | {'yes' if v['met'] else '**no**'} |")
    lines += ["", "## 3-D position error by true phase (mm)", "",
              "Over frames where the tracker has a state (locked, not lost). Beside it the per-frame detection "
              "on the table plane (the paper's method), over frames where it found a ball. Phases are "
              "`phase_physical`; `hidden` (arm over the ball) is the `phase` label.", "",
              "| phase | frames | no state | median | p95 | max | table-plane median | p95 | found |",
              "| --- | --- | --- | --- | --- | --- | --- | --- | --- |"]
    for name, e in metrics["position_error_mm"].items():
        b = e["plane_baseline"]
        lines.append(f"| {name} | {e['frames']} | {e['frames_without_state']} | {_fmt(e['median'])} | "
                     f"{_fmt(e['p95'])} | {_fmt(e['max'], 1)} | {_fmt(b['median'])} | {_fmt(b['p95'])} | {b['n']} |")
    lines += ["", "## Velocity error by true phase (mm/s)", "", "| phase | frames | median | p95 | max |",
              "| --- | --- | --- | --- | --- |"]
    for name, e in metrics["velocity_error_mmps"].items():
        lines.append(f"| {name} | {e['n']} | {_fmt(e['median'], 1)} | {_fmt(e['p95'], 1)} | {_fmt(e['max'], 1)} |")
    oc = metrics["outcome"]
    lines += ["", f"## Judged outcome: {_fmt(100 * oc['agreement'], 1)} % agree", "",
              "| true \\ judged | " + " | ".join(OUTCOMES) + " |", "| --- |" + " --- |" * len(OUTCOMES)]
    for o, row in oc["confusion_true_by_judged"].items():
        lines.append(f"| {o} | " + " | ".join(str(row[j]) for j in OUTCOMES) + " |")
    if oc.get("untracked_episodes"):
        lines += ["", f"Never tracked, so counted as disagreeing whatever the table says (a track that never "
                      f"started judges the table by default): episodes {oc['untracked_episodes']}."]
    cont = metrics["continuity"]
    lines += ["", "## Continuity", "",
              f"{_fmt(100 * cont['never_lost'], 1)} % of episodes never lost (lost: {cont['rule']}). "
              f"Lost episodes: {cont['lost_episodes'] or 'none'}.", "",
              f"Ball radius estimate: |error| median {_fmt(metrics['radius_error_mm']['median'], 2)} mm, "
              f"max {_fmt(metrics['radius_error_mm']['max'], 2)} mm. Bucket centre (first frame): median "
              f"{_fmt(metrics['bucket_error_mm']['median'], 2)} mm, max {_fmt(metrics['bucket_error_mm']['max'], 2)} mm, "
              f"{metrics['bucket_error_mm']['not_found']} episodes without one (the config's centre used).", "",
              "## Cost per frame (ms, median)", "",
              f"- {seg_key.replace('_', ' ')}: {_fmt(cost[seg_key]['median'])} (p90 {_fmt(cost[seg_key]['p90'])}), "
              f"batches of {cost['batch_size']}",
              f"- tracker update: {_fmt(cost['tracker_update']['median'], 3)} (p95 {_fmt(cost['tracker_update']['p95'], 3)})",
              *([f"- window segmentation and geometry: {_fmt(cost['window_segmentation_and_geometry']['median'])} "
                 f"(p90 {_fmt(cost['window_segmentation_and_geometry']['p90'])}), one window at a time"]
                if "window_segmentation_and_geometry" in cost else []),
              "", "## Worst episodes (largest 3-D error)", "",
              "| episode | outcome | judged | max error mm | at t | phase there | lost | radius mm (true) |",
              "| --- | --- | --- | --- | --- | --- | --- | --- |"]
    rows = sorted((t.summary() for t in tracks), key=lambda s: -np.nan_to_num(s["max_error_mm"], nan=1e9))
    for s in rows[:10]:
        lines.append(f"| {s['episode']} | {s['outcome']} | {s['judged']} | {_fmt(s['max_error_mm'], 1)} | "
                     f"{s['worst_t']} | {s['worst_phase']} | {'yes' if s['lost'] else 'no'} | "
                     f"{_fmt(s['radius_mm'])} ({_fmt(s['radius_true_mm'])}) |")
    lines += ["", "## Plots", ""] + [f"![{f}]({f})" for f in files]
    (out / "report.md").write_text("\n".join(lines) + "\n")
