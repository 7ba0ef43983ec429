"""Perception's settings: what the policy is shown of the ball and the bucket, and how it is seen.

:class:`PerceptionConfig` stands beside the env's own :class:`~rl.env.config.EnvConfig` on a
run's spec (:class:`rl.spec.RunSpec`): the source (the simulator's state, the detector, the
tracker), the camera perception is told, the sensor's and the windows' resolutions, how often it
detects, the networks' runtime, its latency and the estimate noise (:class:`EstimateNoise`). The
env itself reads none of it. A registered id names both (:func:`rl.registry.perception_config_for`);
:func:`configs_from_dict` reads them back from a run's ``config.json``, older runs' single
``env_config`` entry included.

Standard library, numpy and :mod:`rl.env.config` only.
"""

from __future__ import annotations

from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any, Literal

import numpy as np

from armstrike import UserError, read_json
from rl.env.config import EnvConfig, env_config_from_dict

__all__ = ["CONFIRM_READS", "JUMP_M", "NOISE_MAX_M", "PERCEPTION_FIELDS", "Calibration", "EstimateNoise", "PerceptionConfig", "Source",
           "configs_from_dict", "perception_config_from_dict", "split_overrides"]

Source = Literal["oracle", "detector", "tracker", "pixels"]
"""Where the ball's and the bucket's positions in the observation come from."""
Calibration = Literal["frame", "nominal", "scene"]
"""The camera (K, T_cam_world) perception is told, fixed at each reset for the episode:
"scene" fits it to the table's calibration markers in the reset's frame
(:mod:`rl.perception.calibration`; a level with markers, the ``aim`` level's default), as a
real rig calibrates against what it sees; "nominal" hands it the rig's nominal camera, so each
episode's jitter is an error it does not know (the stress case, a rig calibrated once);
"frame" hands it each episode's jittered camera exactly (the vision benchmark's floor)."""


@dataclass(frozen=True)
class EstimateNoise:
    """Error added to the ball and bucket estimates in the table plane (the tolerance curves,
    and a noise model to train through in oracle mode). Zero everywhere: no noise, and the
    env draws no random numbers for it.

    Each object has a per-episode offset and per-observation noise. Their sizes are either one
    figure each (a fixed offset length, a Gaussian sigma) or, where the ``*_quantiles_m`` are
    given, drawn from a measured distribution: evenly spaced quantiles (the first at 0, the last
    at 1) of the length, read as an inverse CDF (linear between them), in a random direction.
    The quantiles keep perception's heavy tails, which one figure leaves out; where given they
    are used instead of that part's figure.
    """

    ball_bias_m: float = 0.0
    """Per-episode offset of the ball estimate, this long, in a random direction, metres."""
    ball_sigma_m: float = 0.0
    """Per-observation Gaussian noise on the ball estimate, each horizontal axis, metres."""
    bucket_bias_m: float = 0.0
    """Per-episode offset of the bucket estimate, metres."""
    bucket_sigma_m: float = 0.0
    """Per-observation Gaussian noise on the bucket estimate, metres."""
    ball_bias_quantiles_m: tuple[float, ...] = ()
    """Quantiles of the ball's per-episode offset length, metres (instead of ball_bias_m)."""
    ball_jitter_quantiles_m: tuple[float, ...] = ()
    """Quantiles of the ball's per-observation error length about the episode's offset, metres
    (instead of ball_sigma_m)."""
    bucket_bias_quantiles_m: tuple[float, ...] = ()
    """Quantiles of the bucket's per-episode offset length, metres."""
    bucket_jitter_quantiles_m: tuple[float, ...] = ()
    """Quantiles of the bucket's per-observation error length, metres."""

    def __post_init__(self) -> None:
        for f in QUANTILE_FIELDS:  # JSON gives lists; the model is hashable (the report keys its envs by it)
            object.__setattr__(self, f, tuple(getattr(self, f)))

    @property
    def active(self) -> bool:
        """Whether any of it is non-zero."""
        return any((self.ball_bias_m, self.ball_sigma_m, self.bucket_bias_m, self.bucket_sigma_m,
                    *(any(getattr(self, f)) for f in QUANTILE_FIELDS)))

    def scaled(self, k: float) -> EstimateNoise:
        """Every part of the model times ``k``."""
        return EstimateNoise(**{f.name: (tuple(round(q * k, 9) for q in getattr(self, f.name))
                                         if f.name in QUANTILE_FIELDS else round(getattr(self, f.name) * k, 9))
                                for f in fields(self)})

    def describe(self) -> str:
        """The model in a line, millimetres: each part's figure, or its quantiles' median and
        largest (``ball offset 1.056 mm, sigma 0.212 mm; bucket ...``)."""
        parts = []
        for obj in ("ball", "bucket"):
            words = []
            for name, figure, q in (("offset", getattr(self, f"{obj}_bias_m"), getattr(self, f"{obj}_bias_quantiles_m")),
                                    ("error", getattr(self, f"{obj}_sigma_m"), getattr(self, f"{obj}_jitter_quantiles_m"))):
                if q:
                    median = np.interp(0.5, np.linspace(0.0, 1.0, len(q)), q)
                    words.append(f"{name} median {median * 1e3:.3f} mm, largest {q[-1] * 1e3:.3f}")
                else:
                    words.append(f"{'offset' if name == 'offset' else 'sigma'} {figure * 1e3:.3f} mm")
            parts.append(f"{obj} {', '.join(words)}")
        return "; ".join(parts)

    def check(self, where: str) -> EstimateNoise:
        """``self`` if every figure is metres in [0, :data:`NOISE_MAX_M`] and every quantile list ascends from
        at least two entries, else :class:`UserError` naming ``where`` and the field (an option's
        spelling where ``where`` is one, ``--noise.ball-bias-m``)."""
        for f in fields(self):
            value = getattr(self, f.name)
            name = f"{where}.{f.name.replace('_', '-') if where.startswith('--') else f.name}"
            for v in value if f.name in QUANTILE_FIELDS else (value,):
                if isinstance(v, bool) or not isinstance(v, (int, float)) or not 0 <= v <= NOISE_MAX_M:
                    held = f" holds {v!r}" if f.name in QUANTILE_FIELDS else f" = {value!r}"
                    raise UserError(f"{name}{held}: give metres in [0, {NOISE_MAX_M:g}]")
            if f.name in QUANTILE_FIELDS and value and (len(value) < 2 or any(np.diff(value) < 0)):
                raise UserError(f"{name}: give at least two quantiles in ascending order (the first at "
                                "0, the last at 1), or none")
        return self

    @classmethod
    def read(cls, path: Path) -> EstimateNoise:
        """The model in the ``noise`` entry of a JSON file (``rl fit-noise``'s output)."""
        d = read_json(path, missing_hint="fit one with `python -m rl fit-noise`")
        entry = d.get("noise") if isinstance(d, dict) else None
        if not isinstance(entry, dict):
            raise UserError(f"{path}: no \"noise\" entry (an object of {', '.join(f.name for f in fields(cls))}): "
                            "write it with `python -m rl fit-noise`")
        try:
            noise = cls(**entry)
        except TypeError as exc:
            raise UserError(f"{path}: its \"noise\" entry does not fit ({exc}): write it with `python -m rl "
                            "fit-noise`") from None
        return noise.check(f"{path}: noise")


NOISE_MAX_M = 0.1
"""The largest length :class:`EstimateNoise` takes, metres: a figure, or a quantile's."""

QUANTILE_FIELDS = ("ball_bias_quantiles_m", "ball_jitter_quantiles_m", "bucket_bias_quantiles_m",
                   "bucket_jitter_quantiles_m")
"""The parts of :class:`EstimateNoise` given as quantiles of a length."""


JUMP_M = 0.05
"""A ball read farther than this (metres, on the table's plane) from the last one the filter took
is a jump no resting or rolling ball makes in one step (a rolling level's ball moves about 5 mm
a step; the detector's p95 error is a few millimetres): detector mode's
:class:`~rl.perception.core.LastEstimateFilter` holds it back until :data:`CONFIRM_READS` reads
confirm it (:attr:`PerceptionConfig.jump_gate_m`)."""
CONFIRM_READS = 3
"""Consecutive reads, each within the jump gate of the one before, that make a jump the ball's
new place (a ball moved by the arm, a first read that was the misread)."""


@dataclass(frozen=True)
class PerceptionConfig:
    """How a run perceives the ball and the bucket (every field is perception's; the env reads none)."""

    source: Source = "oracle"
    """Observation source: "oracle" (simulator state), "detector" (vision on the frame),
    "tracker" (the detector's frames through vision's 3-D ball tracker: position and velocity)
    or "pixels" (the camera's frame itself, ``pixels_px`` square, beside the arm's own slots:
    :class:`rl.perception.pixels.PixelsObservation`)."""
    calibration: Calibration = "frame"
    """Detector and tracker modes: the camera perception is told, "frame" (each episode's exact
    camera), "nominal" (the rig's nominal one) or "scene" (fitted to the table's markers at each
    reset; the ``aim`` level's)."""
    latency_frames: int = 0
    """Perception latency: 1 gives each observation the estimate from the previous frame
    (0 or 1)."""
    noise: EstimateNoise = field(default_factory=EstimateNoise)
    """Error injected into the estimates (every source)."""
    window_px: int = 32
    """Tracker mode's fast path: once the track is locked, render and detect only a square of
    this side around the predicted ball (the full frame at reset and after a miss); 0: the
    full frame every step."""
    sensor_px: int = 0
    """The sensor's native resolution, pixels (square), above the acquisition frame's
    ``image_size_px`` (e.g. 512 over 128): the ball and the bucket of every full frame are read
    again from regions of interest at this resolution (:mod:`rl.perception.native`), segmented
    by ``native_detector``; 0: the acquisition frame alone."""
    native_detector: str | None = None
    """With ``sensor_px``: a checkpoint trained at that resolution (``python -m datagen render
    --resolution 512``, then ``python -m vision train --encoder-depth 3 --crop 64``); None: the
    colour stand-in's own reads when it is the detector (a checkpoint needs one)."""
    native_ball_px: int = 64
    """With ``sensor_px``: the side of the ball's region of interest, native pixels."""
    native_bucket_px: int = 128
    """With ``sensor_px``: the side of the bucket's region of interest, native pixels."""
    native_window_px: int = 64
    """With ``sensor_px``, tracker mode: the fast path's window is read at native resolution,
    this side, native pixels, centred where the ``window_px`` window of the acquisition frame
    would be."""
    detector_backend: str = "auto"
    """Detector and tracker modes: the networks' runtime, one of ``vision.runtime.RUNTIMES``
    ("torch", "onnxruntime", "openvino", "openvino-int8", "onnxruntime-int8"), or "auto": the
    fastest on this CPU, measured once per checkpoint and cached
    (``rl.perception.detectors.resolve_backends``)."""
    window_detector: str | None = None
    """Tracker mode's fast path: a lighter checkpoint that segments the windows
    (``python -m vision train --encoder-depth 3 --crop 32``; ``vision.Detector.use_for_windows``);
    None: the detector segments them too."""
    detect_every: int = 1
    """Detector mode: render and detect at every reset and every k-th step; in between the
    observation keeps the last estimate. 1 (every step) is the paper's; the ball rests until
    the first contact, which ends the episode, so a larger k mostly saves detector time."""
    pixels_px: int = 64
    """Pixels source: the side of the frame the policy sees, pixels (rendered at it)."""
    jump_gate_m: float = JUMP_M
    """Detector mode: a ball read this far (metres, on the table) or farther from the last one
    taken is held back until :data:`CONFIRM_READS` reads confirm it; 0: no gate, every read taken
    (tracker mode gates with its filter's own innovation test)."""

    @property
    def perceives(self) -> bool:
        """Whether the estimates come from frames (detector and tracker modes; the pixels source
        shows the frame itself and estimates nothing)."""
        return self.source in ("detector", "tracker")


PERCEPTION_FIELDS = frozenset(f.name for f in fields(PerceptionConfig))
"""The names of :class:`PerceptionConfig`'s fields (none is also an :class:`EnvConfig` field)."""
ENV_FIELDS = frozenset(f.name for f in fields(EnvConfig))


def split_overrides(overrides: dict[str, Any], where: str) -> tuple[dict[str, Any], dict[str, Any]]:
    """``overrides`` as ``(EnvConfig fields, PerceptionConfig fields)``.

    Raises:
        UserError: a name that is neither's, naming ``where``.
    """
    unknown = sorted(set(overrides) - PERCEPTION_FIELDS - ENV_FIELDS)
    if unknown:
        raise UserError(f"{where}: {', '.join(unknown)} is not a setting: use EnvConfig's fields "
                        f"({', '.join(sorted(ENV_FIELDS))}) or PerceptionConfig's ({', '.join(sorted(PERCEPTION_FIELDS))})")
    return ({k: v for k, v in overrides.items() if k in ENV_FIELDS},
            {k: v for k, v in overrides.items() if k in PERCEPTION_FIELDS})


def perception_config_from_dict(d: dict[str, Any]) -> PerceptionConfig:
    """Rebuild a :class:`PerceptionConfig` from ``dataclasses.asdict`` output.

    Raises:
        UserError: a field this version does not know.
    """
    entry = dict(d)
    try:
        entry["noise"] = EstimateNoise(**entry.get("noise", {}))
        return PerceptionConfig(**entry)
    except TypeError as exc:
        raise UserError(f"a run's perception config does not fit this rl ({exc}): start a new run") from exc


def configs_from_dict(env: dict[str, Any], perception: dict[str, Any] | None = None) -> tuple[EnvConfig, PerceptionConfig]:
    """A run's env and perception configs from its ``config.json`` entries (``env_config`` and
    ``perception``). Older runs recorded one ``env_config`` holding both: its perception fields
    are read from there when ``perception`` is None.

    Raises:
        UserError: a field this version does not know.
    """
    env = dict(env)
    own = {k: env.pop(k) for k in list(env) if k in PERCEPTION_FIELDS}
    return env_config_from_dict(env), perception_config_from_dict(perception if perception is not None else own)
