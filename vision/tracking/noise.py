"""A detector checkpoint's ``tracker.json``: the tracker's measurement noise fitted to it.

``python -m vision fit-tracker`` (:mod:`vision.tracking.fit`) writes it beside the weights;
:meth:`vision.detector.Detector.load` reads it with :func:`read_tracker_noise` into
``Detector.tracker_noise``, which ``track-benchmark`` and rl's tracker mode lay over
:class:`~vision.tracking.types.TrackerConfig`. Torch-free, so the detector and the fit can
both import it without importing each other.
"""

from __future__ import annotations

from pathlib import Path

from armstrike import UserError, check_range, read_json

__all__ = ["FIELDS", "MAX_SIGMA_M", "MAX_SIGMA_PX", "RANGES", "TRACKER_NOISE_FORMAT", "TRACKER_NOISE_NAME", "read_tracker_noise"]

TRACKER_NOISE_NAME = "tracker.json"
TRACKER_NOISE_FORMAT = "armstrike-tracker-noise"
FIELDS = ("radius_px_scale", "sigma_r_px", "sigma_uv_px", "sigma_uv_partial_px", "radius_flight_sigma_m")
"""The :class:`~vision.tracking.types.TrackerConfig` fields a fit sets."""
MAX_SIGMA_PX = 100.0
"""The largest pixel noise figure accepted: a standard deviation of 100 px is a detector
that sees nothing, not a noise level (the defaults are 0.08 to 1.5 px)."""
MAX_SIGMA_M = 0.05
"""The largest flight radius error accepted, metres: twice a ball's radius (default 0.3 mm)."""
RANGES = {"radius_px_scale": (0.5, 2.0), "sigma_r_px": (0.0, MAX_SIGMA_PX), "sigma_uv_px": (0.0, MAX_SIGMA_PX),
          "sigma_uv_partial_px": (0.0, MAX_SIGMA_PX), "radius_flight_sigma_m": (0.0, MAX_SIGMA_M)}
"""Each field's accepted range on load (exclusive of 0 for the noise figures, which are
standard deviations, and bounded above by :data:`MAX_SIGMA_PX` or :data:`MAX_SIGMA_M`; the
rendered silhouette's scale is near 1)."""
FIT = "fit it again with python -m vision fit-tracker"


def read_tracker_noise(folder: Path) -> dict[str, float] | None:
    """A checkpoint folder's fitted noise fields (``tracker.json``), or None if it has none.

    Raises:
        UserError: the file is not a tracker-noise file, names fields a fit does not set, or
            holds a value out of range (:data:`RANGES`: a noise figure that is not a positive
            number up to :data:`MAX_SIGMA_PX` px or :data:`MAX_SIGMA_M` m, a radius scale
            outside [0.5, 2]).
    """
    path = Path(folder) / TRACKER_NOISE_NAME
    if not path.exists():
        return None
    doc = read_json(path, invalid_hint=FIT)
    if not isinstance(doc, dict) or doc.get("format") != TRACKER_NOISE_FORMAT:
        raise UserError(f"{path}: not an {TRACKER_NOISE_FORMAT} file: {FIT}")
    fields = doc.get("fields", {})
    if not isinstance(fields, dict):
        raise UserError(f"{path}: fields is not an object: {FIT}")
    unknown = set(fields) - set(FIELDS)
    if unknown:
        raise UserError(f"{path}: unknown fields {sorted(unknown)}: {FIT}")
    for k, v in fields.items():
        low, high = RANGES[k]
        check_range(f"{path}: {k}", v, low, high, low_open=low == 0.0, hint=FIT)
    return {k: float(v) for k, v in fields.items()}
