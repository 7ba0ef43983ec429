"""Configuration of the BucketStrike environment: task, source, action, workspace, reward, roll-out.

Every length is in metres in the world frame of :mod:`sim` (robot base at the
origin, ball centre starting at (0.8, 0, 0), bucket centred at (0.97, 0, -0.1)).
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any, Literal

import numpy as np

from armstrike import UserError, read_json
from sim.robot import RobotConfig

__all__ = ["NOISE_MAX_M", "Calibration", "EnvConfig", "EstimateNoise", "RewardConfig", "RolloutConfig", "Shaping", "Source",
           "env_config_from_dict"]

log = logging.getLogger(__name__)

Source = Literal["oracle", "detector", "tracker"]
"""Where the ball's and the bucket's positions in the observation come from."""
Calibration = Literal["frame", "nominal", "scene"]
"""The camera (K, T_cam_world) perception is told, fixed at each reset for the episode:
"scene" fits it to the table's calibration markers in the reset's frame
(:mod:`rl.perception.calibration`; a level with markers, the ``aim`` level's default), as a
real rig calibrates against what it sees; "nominal" hands it the rig's nominal camera, so each
episode's jitter is an error it does not know (the stress case, a rig calibrated once);
"frame" hands it each episode's jittered camera exactly (the vision benchmark's floor)."""
Shaping = Literal["paper", "line"]
"""Reward form: the paper's (section 2.4) or the paper's plus the aiming-line term (called
"aim" before the ``aim`` level took that name; old run configs are migrated)."""


@dataclass(frozen=True)
class RewardConfig:
    """The two-phase reward of the paper's section 2.4, with its weights.

    Phase 1 (before the first bat-ball contact), every step::

        r = -dist_weight * |tip - ball| - step_weight * |delta_tip|

    Phase 2 (after the contact the arm stops and the ball's roll-out is simulated),
    once, on the last step::

        r = -final_dist_weight * |ball_final_xy - bucket_xy| + success_bonus * is_success

    With ``shaping="line"`` phase 1 also pays ``-aim_weight * d_aim`` where ``d_aim``
    is the tip's distance from the bucket-to-ball line behind the ball (the
    scripted striker's aiming line); this is an addition to the paper, off by default.
    """

    shaping: Shaping = "paper"
    """"paper": the paper's two-phase form; "line": plus the aiming-line term."""
    dist_weight: float = 0.1
    """Phase 1 penalty per metre of bat-tip-to-ball distance, per step."""
    step_weight: float = 0.1
    """Phase 1 penalty per metre of commanded tip displacement, per step."""
    final_dist_weight: float = 10.0
    """Phase 2 penalty per metre of the ball's final horizontal distance from the bucket centre."""
    success_bonus: float = 10.0
    """Phase 2 bonus when the ball ends inside the bucket."""
    aim_weight: float = 0.5
    """Per-step penalty per metre off the aiming line (only with shaping="line")."""
    no_contact_final: bool = False
    """An episode truncated before any contact also pays phase 2's reward (no bonus) for the
    ball where it lies, so that never striking scores as a strike that left the ball where
    it was; False: no final reward (the paper's), which lets a policy learn to hover."""


@dataclass(frozen=True)
class RolloutConfig:
    """Phase 2: how long the ball's roll-out runs and when it counts as over."""

    max_time_s: float = 4.0
    """Longest simulated roll-out after the contact, seconds."""
    check_every: int = 4
    """Physics steps between two checks of the ball's state."""
    rest_speed_mps: float = 0.005
    """Below this speed a ball on the table is at rest (the roll-out ends, no success)."""
    settle_in_bucket: bool = False
    """Wait until the ball comes to rest inside the bucket; False ends the roll-out as
    soon as the ball's centre is one radius below the rim inside the walls, from where
    it cannot leave (the same outcome, several times cheaper)."""
    fallen_margin_m: float = 0.05
    """A ball this far below the bucket's floor has fallen past it (the roll-out ends)."""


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


@dataclass(frozen=True)
class EnvConfig:
    """The BucketStrike env: which task, which perception source, the robot's action, the reward."""

    source: Source = "oracle"
    """Observation source: "oracle" (simulator state), "detector" (vision on the frame) or
    "tracker" (the detector's frames through vision's 3-D ball tracker: position and velocity)."""
    task: str = "paper"
    """The level: a name in :data:`rl.env.tasks.TASKS` ("paper": the paper's task)."""
    max_steps: int = 125
    """Control steps per episode before truncation (the paper's 125)."""
    robot: RobotConfig = field(default_factory=RobotConfig)
    """The robot: action scale n, the bat's pitch phi, the workspace box (:class:`sim.robot.RobotConfig`)."""
    ball_y_range_m: float = 0.1
    """Half-width y of the ball's start, (0.8, U(-y, y), 0) (the paper's Fig. 9 protocol)."""
    ball_x_m: float | None = None
    """Pin the ball's start x, metres (the ``aim`` level, whose ball x is otherwise drawn over
    its strike region; the paper's level always starts at x = 0.8)."""
    bucket_jitter_m: float = 0.0
    """Bucket centre jitter at reset: y in U(-j, j), x in U(0, j) (away from the table)."""
    appearance: str | None = None
    """Detector mode's look randomisation at reset: a preset of :mod:`sim.randomization`
    ("none", "light", "full") or a JSON config file; None: the detector's own training-set
    config (from its checkpoint; "none" for the colour stand-in)."""
    reward: RewardConfig = field(default_factory=RewardConfig)
    """The reward's form and weights."""
    rollout: RolloutConfig = field(default_factory=RolloutConfig)
    """Phase 2 roll-out settings."""
    image_size_px: int = 128
    """Top-down frame size in detector mode, pixels (square)."""
    calibration: Calibration = "frame"
    """Detector and tracker modes: the camera perception is told, "frame" (each episode's exact
    camera), "nominal" (the rig's nominal one) or "scene" (fitted to the table's markers at each
    reset; the ``aim`` level's)."""
    latency_frames: int = 0
    """Perception latency: 1 gives each observation the estimate from the previous frame
    (0 or 1)."""
    noise: EstimateNoise = field(default_factory=EstimateNoise)
    """Error injected into the estimates (both modes)."""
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
    ("torch", "onnxruntime", "openvino", "openvino-int8"), or "auto": the fastest on this CPU,
    measured once per checkpoint and cached (``rl.perception.detectors.resolve_backends``)."""
    window_detector: str | None = None
    """Tracker mode's fast path: a lighter checkpoint that segments the windows
    (``python -m vision train --encoder-depth 3 --crop 32``; ``vision.Detector.use_for_windows``);
    None: the detector segments them too."""
    detect_every: int = 1
    """Detector mode: render and detect at every reset and every k-th step; in between the
    observation keeps the last estimate. 1 (every step) is the paper's; the ball rests until
    the first contact, which ends the episode, so a larger k mostly saves detector time."""


_RETIRED = {"control_substeps": 4, "randomize_appearance": None}
_ROBOT_KEYS = ("action_scale_m", "phi_rad", "workspace_min_xyz", "workspace_max_xyz")
"""Robot fields that older run configs held flat in the env config."""
"""Fields of older run configs: the physics owns the control rate now (``sim.PhysicsConfig``),
and the look randomisation is one preset or file (``appearance``)."""


def env_config_from_dict(d: dict[str, Any]) -> EnvConfig:
    """Rebuild an :class:`EnvConfig` from ``dataclasses.asdict`` output (as stored in config.json).

    Older configs load too: their flat robot fields go into ``robot``, ``control_substeps``
    (now the physics' own) and ``randomize_appearance`` are dropped, and the retired
    ``appearance="jitter"`` becomes None (the detector's own looks), each with a warning
    when it mattered.

    Raises:
        UserError: a field this version does not know.
    """
    fields = dict(d)
    for key, default in _RETIRED.items():
        if key in fields and fields.pop(key) not in (default, None):
            log.warning("run config: %s is no longer an env setting; ignored", key)
    if fields.get("appearance") == "jitter":
        log.warning("run config: appearance 'jitter' is retired: using the detector's own looks")
        fields["appearance"] = None
    reward = dict(fields.get("reward", {}))
    if reward.get("shaping") == "aim":  # renamed: "aim" names the level now
        fields["reward"] = reward | {"shaping": "line"}
    robot = dict(fields.pop("robot", {}))
    robot |= {k: fields.pop(k) for k in _ROBOT_KEYS if k in fields}
    for key in ("workspace_min_xyz", "workspace_max_xyz"):
        if key in robot:
            robot[key] = tuple(robot[key])
    try:
        fields["robot"] = RobotConfig(**robot)
        fields["reward"] = RewardConfig(**fields.get("reward", {}))
        fields["rollout"] = RolloutConfig(**fields.get("rollout", {}))
        fields["noise"] = EstimateNoise(**fields.get("noise", {}))
        return EnvConfig(**fields)
    except TypeError as exc:
        raise UserError(f"a run's env config does not fit this rl ({exc}): start a new run") from exc
