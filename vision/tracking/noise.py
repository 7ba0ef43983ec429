"""A detector checkpoint's ``tracker.json``: the tracker's measurement noise fitted to it.

``python -m vision fit-tracker`` (:mod:`vision.tracking.fit`) writes it beside the weights;
:meth:`vision.detector.Detector.load` reads it with :func:`read_tracker_noise` into
``Detector.tracker_noise``, which ``track-benchmark`` and rl's tracker mode lay over
:class:`~vision.tracking.types.TrackerConfig`. Torch-free, so the detector and the fit can
both import it without importing each other.
"""

from __future__ import annotations

from pathlib import Path

from armstrike import UserError, read_json

__all__ = ["FIELDS", "TRACKER_NOISE_FORMAT", "TRACKER_NOISE_NAME", "read_tracker_noise"]

TRACKER_NOISE_NAME = "tracker.json"
TRACKER_NOISE_FORMAT = "armstrike-tracker-noise"
FIELDS = ("radius_px_scale", "sigma_r_px", "sigma_uv_px", "sigma_uv_partial_px", "radius_flight_sigma_m")
"""The :class:`~vision.tracking.types.TrackerConfig` fields a fit sets."""


def read_tracker_noise(folder: Path) -> dict[str, float] | None:
    """A checkpoint folder's fitted noise fields (``tracker.json``), or None if it has none.

    Raises:
        UserError: the file is not a tracker-noise file or names fields a fit does not set.
    """
    path = Path(folder) / TRACKER_NOISE_NAME
    if not path.exists():
        return None
    doc = read_json(path, invalid_hint="fit it again with python -m vision fit-tracker")
    if not isinstance(doc, dict) or doc.get("format") != TRACKER_NOISE_FORMAT:
        raise UserError(f"{path}: not an {TRACKER_NOISE_FORMAT} file: fit it again with python -m vision fit-tracker")
    fields = doc.get("fields", {})
    unknown = set(fields) - set(FIELDS)
    if unknown:
        raise UserError(f"{path}: unknown fields {sorted(unknown)}: fit it again with python -m vision fit-tracker")
    return {k: float(v) for k, v in fields.items()}
