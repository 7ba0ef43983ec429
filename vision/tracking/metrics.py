"""The track benchmark's figures: errors by true phase, outcome agreement, continuity, and
issue 11's targets (:func:`summarise` over :class:`vision.tracking.episode.EpisodeTrack` s).

Phases are the dataset's ``phase_physical`` (``datagen.episode.Geometry``); the airborne
frames are also split at the ball's first contact with the bucket's rim or walls
(:func:`vision.tracking.episode.after_bucket_contact`), since a bounce is what the flight model knows least.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from vision.benchmark import error_stats
from vision.sequences import OUTCOMES
from vision.tracking.episode import LOST_RUN_FRAMES, VISIBLE_FRACTION, EpisodeTrack

__all__ = ["AIRBORNE_SPLIT", "FAST_ROLLING", "TARGETS", "summarise"]

PHYSICAL_PHASES = ("resting", "rolling", "airborne", "in_bucket", "off_table")
GROUPS = {"table": ("resting", "rolling"), "airborne": ("airborne",)}
"""Phase groups of the targets (by ``phase_physical``)."""
FAST_ROLLING_MPS = (0.8, 1.2)
"""The speed band of the motion-blur target: rolling on the table at 0.8-1.2 m/s."""
FAST_ROLLING = "rolling_0.8-1.2mps"
AIRBORNE_SPLIT = ("airborne_before_bucket_contact", "airborne_after_bucket_contact")
TARGETS = {
    "table_median_mm": (1.0, "<="), "table_p95_mm": (3.0, "<="),
    "airborne_median_mm": (5.0, "<="), "airborne_p95_mm": (15.0, "<="),
    "rolling_velocity_median_mmps": (20.0, "<="),
    "outcome_agreement": (0.99, ">="), "never_lost": (0.99, ">="),
    "fast_rolling_median_mm": (1.5, "<="),
}
"""Issue 11's targets: value and the comparison that meets it."""


def _phase_masks(tracks: list[EpisodeTrack]) -> dict[str, np.ndarray]:
    physical = np.concatenate([t.phase_physical for t in tracks])
    shown = np.concatenate([t.phase for t in tracks])
    masks = {p: physical == p for p in PHYSICAL_PHASES}
    masks["hidden"] = shown == "hidden"
    for name, members in GROUPS.items():
        masks[name] = np.isin(physical, members)
    speed = np.concatenate([np.linalg.norm(t.v_true, axis=1) for t in tracks])
    low, high = FAST_ROLLING_MPS
    masks[FAST_ROLLING] = (physical == "rolling") & (speed >= low) & (speed <= high)
    after = np.concatenate([t.after_contact if t.after_contact is not None else np.zeros(len(t.phase), bool)
                            for t in tracks])
    masks[AIRBORNE_SPLIT[0]], masks[AIRBORNE_SPLIT[1]] = masks["airborne"] & ~after, masks["airborne"] & after
    return masks


def summarise(tracks: list[EpisodeTrack]) -> dict[str, Any]:
    """Position and velocity errors by true phase, outcomes, continuity and the target table."""
    err = np.concatenate([t.error_mm for t in tracks])
    plane = np.concatenate([1000 * np.linalg.norm(t.xyz_plane - t.xyz_true, axis=1) for t in tracks])
    verr = np.concatenate([1000 * np.linalg.norm(t.v - t.v_true, axis=1) for t in tracks])
    has = np.concatenate([t.has_state for t in tracks])
    position, velocity = {}, {}
    for name, m in _phase_masks(tracks).items():
        position[name] = {**error_stats(err[m & has]), "frames": int(m.sum()),
                          "frames_without_state": int((m & ~has).sum()),
                          "plane_baseline": error_stats(plane[m])}
        velocity[name] = error_stats(verr[m & has])
    confusion = {o: dict.fromkeys(OUTCOMES, 0) for o in OUTCOMES}
    for t in tracks:
        confusion[t.outcome][t.judged] += 1
    # a track that never started judges "table" by default (nothing seen to move): a guess,
    # counted as wrong whatever the truth
    untracked = [t.episode for t in tracks if not t.has_state.any()]
    agree = float(np.mean([t.outcome == t.judged and t.has_state.any() for t in tracks]))
    never_lost = float(np.mean([not t.lost for t in tracks]))
    figures = {
        "table_median_mm": position["table"]["median"], "table_p95_mm": position["table"]["p95"],
        "airborne_median_mm": position["airborne"]["median"], "airborne_p95_mm": position["airborne"]["p95"],
        "rolling_velocity_median_mmps": velocity["rolling"]["median"],
        "outcome_agreement": agree, "never_lost": never_lost,
        "fast_rolling_median_mm": position[FAST_ROLLING]["median"],
    }
    targets = {k: {"value": figures[k], "target": v, "op": op,
                   "met": bool(np.isfinite(figures[k]) and (figures[k] <= v if op == "<=" else figures[k] >= v))}
               for k, (v, op) in TARGETS.items()}
    radius_err = np.array([1000 * (t.radius_m - t.radius_true) for t in tracks])
    bucket_err = np.array([1000 * np.linalg.norm(t.bucket_xy - t.bucket_true_xy) for t in tracks])
    return {
        "episodes": len(tracks), "frames": int(err.size), "targets": targets,
        "position_error_mm": position, "velocity_error_mmps": velocity,
        "outcome": {"agreement": agree, "confusion_true_by_judged": confusion, "untracked_episodes": untracked,
                    "rule": "an episode whose track never started counts as disagreeing"},
        "continuity": {"never_lost": never_lost, "lost_episodes": [t.episode for t in tracks if t.lost],
                       "rule": f"visible (in view, >= {VISIBLE_FRACTION:.0%} visible, not off the table) "
                               f"and unmeasured >= {LOST_RUN_FRAMES} frames in a row"},
        "radius_error_mm": error_stats(np.abs(radius_err)),
        "bucket_error_mm": {**error_stats(bucket_err), "not_found": int(np.isnan(bucket_err).sum())},
    }
