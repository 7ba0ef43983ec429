"""The paper's figures: reward and success over training (Fig. 8), success against y (Fig. 9),
tip and ball trajectories (Figs. 10-11), and a top-down rollout GIF with the detections drawn.

Every writer saves to a temporary file and renames it into place.
"""

from __future__ import annotations

import csv
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from armstrike import atomic_path, pyplot
from sim import SceneConfig

__all__ = ["draw_detection", "plot_learning_curves", "plot_success_curves", "plot_success_vs_y",
           "plot_trajectories", "plot_training", "write_gif"]


def _pyplot():  # noqa: ANN202
    return pyplot()  # matplotlib, imported on first use


def _save(fig: Any, path: Path) -> None:
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=100)


def plot_training(episodes_csv: Path, path: Path, window: int = 100) -> None:
    """Fig. 8a (episode reward over training) and 8b (success rate per ``window`` episodes)."""
    plt = _pyplot()
    with Path(episodes_csv).open() as f:
        rows = list(csv.DictReader(f))
    reward = np.array([float(r["reward"]) for r in rows])
    success = np.array([int(r["success"]) for r in rows])
    fig, (a, b) = plt.subplots(1, 2, figsize=(11, 3.8))
    a.plot(reward, lw=0.4, alpha=0.5, label="episode")
    if len(reward) >= window:
        a.plot(np.arange(window - 1, len(reward)), np.convolve(reward, np.ones(window) / window, "valid"),
               lw=1.5, label=f"mean of {window}")
    a.set(xlabel="episode", ylabel="reward", title="(a) reward through training")
    a.legend(loc="lower right")
    n_blocks = len(success) // window
    if n_blocks:
        rate = success[: n_blocks * window].reshape(n_blocks, window).mean(1)
        b.bar(np.arange(n_blocks) * window, rate * 100, width=window * 0.9, align="edge")
    b.set(xlabel="episode", ylabel="success (%)", ylim=(0, 100), title=f"(b) success per {window} episodes")
    fig.tight_layout()
    _save(fig, Path(path))
    plt.close(fig)


def plot_success_vs_y(table: Mapping[str, Sequence[Mapping[str, float]]], path: Path) -> None:
    """Fig. 9: success rate (with its 95% interval) against the ball's start range y.

    Args:
        table: policy name -> rows with keys ``y_m``, ``success_rate``, ``ci_low``, ``ci_high``.
        path: PNG to write.
    """
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(6, 4))
    for name, rows in table.items():
        y = np.array([r["y_m"] for r in rows])
        p = np.array([r["success_rate"] for r in rows]) * 100
        lo = np.clip(p - np.array([r["ci_low"] for r in rows]) * 100, 0.0, None)
        hi = np.clip(np.array([r["ci_high"] for r in rows]) * 100 - p, 0.0, None)
        ax.errorbar(y, p, yerr=[lo, hi], marker="o", capsize=3, label=name)
    ax.set(xscale="log", xlabel="ball start y range (m): (0.8, U(-y, y), 0)", ylabel="success (%)",
           ylim=(0, 102), title="success against the start offset (Fig. 9 protocol)")
    ax.axhline(90, color="grey", lw=0.8, ls=":")
    ax.legend()
    fig.tight_layout()
    _save(fig, Path(path))
    plt.close(fig)


def plot_success_curves(panels: Sequence[tuple[str, Mapping[str, Sequence[Mapping[str, float]]]]],
                        path: Path, title: str,
                        marks: Sequence[Sequence[tuple[float, str]]] = ()) -> None:
    """Success (with its 95% interval) against a perturbation, one panel each.

    Args:
        panels: ``(x label, policy name -> rows)``; rows with keys ``x``, ``success_rate``,
            ``ci_low``, ``ci_high``.
        path: PNG to write.
        title: the figure's title.
        marks: per panel, ``(x, label)`` vertical lines (e.g. a detector's measured error).
    """
    plt = _pyplot()
    fig, axes = plt.subplots(1, len(panels), figsize=(4.5 * len(panels), 3.4), squeeze=False)
    for k, (ax, (xlabel, curves)) in enumerate(zip(axes[0], panels, strict=True)):
        for name, rows in curves.items():
            p = np.array([r["success_rate"] for r in rows])
            err = [np.clip(p - [r["ci_low"] for r in rows], 0, None), np.clip([r["ci_high"] for r in rows] - p, 0, None)]
            ax.errorbar([r["x"] for r in rows], p, yerr=err, marker="o", capsize=3, label=name)
        for (x, label), style in zip(marks[k] if k < len(marks) else (), ("--", ":", "-."), strict=False):
            ax.axvline(x, color="k", ls=style, lw=1, label=label)
        ax.set(xlabel=xlabel, ylabel="success", ylim=(-0.02, 1.02))
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    fig.suptitle(title)
    fig.tight_layout()
    _save(fig, Path(path))
    plt.close(fig)


def plot_learning_curves(curves: Mapping[str, Mapping[str, Sequence[float]]], path: Path,
                         target: float | None = None, budget_steps: float | None = None) -> None:
    """Success through training per run (:func:`rl.training.run.learning_curve`): training episodes
    as lines, the deterministic evaluations as dots; ``target`` and ``budget_steps`` drawn."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(9, 3.8))
    for k, (name, c) in enumerate(curves.items()):
        colour = f"C{k}"
        ax.plot(np.asarray(c["steps"]) / 1e6, c["train_success"], color=colour, lw=1.2, label=f"{name} (training)")
        if c.get("eval_steps"):
            ax.plot(np.asarray(c["eval_steps"]) / 1e6, c["eval_success"], "o", color=colour, ms=3, alpha=0.6,
                    label=f"{name} (evaluations)")
    if target is not None:
        ax.axhline(target, color="k", ls="--", lw=1, label=f"target {100 * target:.0f}%")
    if budget_steps is not None:
        ax.axvline(budget_steps / 1e6, color="k", ls=":", lw=1, label="step budget")
    ax.set(xlabel="env steps (millions)", ylabel="success", ylim=(-0.02, 1.02), title="PPO success through training")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, loc="center left", bbox_to_anchor=(1.01, 0.5))
    fig.tight_layout()
    _save(fig, Path(path))
    plt.close(fig)


def plot_recipe_curves(groups: Mapping[str, Sequence[Mapping[str, Sequence[float]]]], path: Path,
                       target: float | None = None, budget_steps: float | None = None,
                       key: str = "eval_success") -> None:
    """Each recipe's (or learner's) deterministic evaluations through training: the mean over its
    seeds as a line, their min-max as a band, on the steps every seed reached; ``target`` and
    ``budget_steps`` drawn, and where each fine-tuning began (a curve's ``starts``).

    Args:
        groups: label -> the seeds' curves (:func:`rl.training.run.learning_curve`).
        key: what is drawn: ``"eval_success"``, or ``"eval_reward"`` (the evaluations' mean
            episode reward; curves without it are left out).
    """
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(8, 3.8))
    for k, (label, curves) in enumerate(groups.items()):
        curves = [c for c in curves if c.get("eval_steps") and len(c.get(key) or []) == len(c["eval_steps"])]
        if not curves:
            continue
        end = min(max(c["eval_steps"]) for c in curves)
        grid = np.unique(np.concatenate([np.asarray(c["eval_steps"], float) for c in curves]))
        grid = grid[grid <= end]
        ys = np.array([np.interp(grid, c["eval_steps"], c[key]) for c in curves])
        ax.plot(grid / 1e6, ys.mean(axis=0), color=f"C{k}", lw=1.6, label=f"{label} ({len(curves)} seeds: mean)")
        if len(curves) > 1:
            ax.fill_between(grid / 1e6, ys.min(axis=0), ys.max(axis=0), color=f"C{k}", alpha=0.2,
                            label=f"{label}: min-max")
        starts = sorted({x for c in curves for x in c.get("starts") or [c.get("init_steps")] if x})
        for j, step in enumerate(starts):
            ax.axvline(step / 1e6, color=f"C{k}", ls="-.", lw=1,
                       label=f"{label}: fine-tuning from here" if j == 0 else None)
    reward = key == "eval_reward"
    if target is not None and not reward:
        ax.axhline(target, color="k", ls="--", lw=1, label=f"target {100 * target:.0f}%")
    if budget_steps is not None:
        ax.axvline(budget_steps / 1e6, color="k", ls=":", lw=1, label="step budget")
    if reward:
        ax.set(xlabel="env steps (millions)", ylabel="mean episode reward (evaluations)",
               title="reward through training, mean and spread over seeds")
    else:
        ax.set(xlabel="env steps (millions)", ylabel="success (evaluations)", ylim=(-0.02, 1.02),
               title="success through training, mean and spread over seeds")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, loc="center left", bbox_to_anchor=(1.01, 0.5))
    fig.tight_layout()
    _save(fig, Path(path))
    plt.close(fig)


def plot_trajectories(traces: Sequence[Mapping[str, Any]], scene: SceneConfig, path: Path) -> None:
    """Figs. 10-11: tip (red) and ball (orange; tracked: dashed green) paths in the front (yOz),
    xOz and top (xOy) planes.

    Args:
        traces: dicts with ``tip_xyz`` and ``ball_xyz`` lists of ``(3,)`` points and a ``label``;
            optionally ``tracked_xyz``, the ball as the tracker saw it (dashed, green).
        scene: for the table and the bucket outline.
        path: PNG to write.
    """
    plt = _pyplot()
    fig, axes = plt.subplots(1, 3, figsize=(14, 4))
    k, t = scene.bucket, scene.table
    planes = [("front plane (yOz)", 1, 2), ("xOz plane", 0, 2), ("top view (xOy)", 0, 1)]
    for ax, (title, i, j) in zip(axes, planes, strict=True):
        for n, tr in enumerate(traces):
            tip, ball = np.asarray(tr["tip_xyz"]), np.asarray(tr["ball_xyz"])
            alpha = 1.0 if n == 0 else 0.5
            ax.plot(tip[:, i], tip[:, j], color="red", lw=1.2, alpha=alpha,
                    label="bat tip" if n == 0 else None)
            ax.plot(ball[:, i], ball[:, j], color="orange", lw=1.2, alpha=alpha,
                    label="ball" if n == 0 else None)
            tracked = np.asarray(tr.get("tracked_xyz") or np.empty((0, 3)), dtype=float).reshape(-1, 3)
            if len(tracked):
                ax.plot(tracked[:, i], tracked[:, j], color="green", lw=1.0, ls="--", alpha=alpha,
                        label="ball, tracked from the frames" if n == 0 else None)
        cx, cy, cz = k.centre_xyz
        e = k.outer_half_extent
        centre = {0: cx, 1: cy, 2: cz}
        half = {0: e, 1: e, 2: k.height / 2}
        ax.add_patch(plt.Rectangle((centre[i] - half[i], centre[j] - half[j]), 2 * half[i], 2 * half[j],
                                   fill=False, color="tab:blue", lw=1.5))
        if j == 2:
            lo, hi = (t.x_min, t.x_max) if i == 0 else (-t.half_width, t.half_width)
            ax.plot([max(lo, 0.3 if i == 0 else -0.3), hi if i == 0 else 0.3], [t.top_z] * 2,
                    color="sienna", lw=2)
        ax.set(title=title, xlabel="xyz"[i] + " (m)", ylabel="xyz"[j] + " (m)", aspect="equal")
    axes[0].legend(loc="upper right")
    fig.tight_layout()
    _save(fig, Path(path))
    plt.close(fig)


def draw_detection(rgb: np.ndarray, det: Any | None) -> np.ndarray:
    """A copy of ``rgb`` (H, W, 3) uint8 with the detected ball (circle) and bucket (cross) drawn."""
    import cv2

    img = np.ascontiguousarray(rgb.copy())
    if det is None:
        return img
    if det.ball_found and np.all(np.isfinite(det.ball_uv_px)):
        r = det.ball_radius_px if np.isfinite(det.ball_radius_px) else 5.0
        u, v = (int(round(c)) for c in det.ball_uv_px)
        cv2.circle(img, (u, v), max(int(round(r)), 2), (0, 255, 0), 1)
    if det.bucket_found and np.all(np.isfinite(det.bucket_uv_px)):
        u, v = (int(round(c)) for c in det.bucket_uv_px)
        cv2.drawMarker(img, (u, v), (255, 255, 0), cv2.MARKER_CROSS, 8, 1)
    return img


def write_gif(frames: Sequence[np.ndarray], path: Path, fps: int = 15, scale: int = 2) -> None:
    """Write ``(H, W, 3)`` uint8 frames as a looping GIF, enlarged ``scale`` times."""
    import imageio.v3 as iio

    big = [np.repeat(np.repeat(f, scale, 0), scale, 1) for f in frames]
    path = Path(path)
    with atomic_path(path) as tmp:
        iio.imwrite(tmp, np.stack(big), extension=".gif", duration=1000 / fps, loop=0)
