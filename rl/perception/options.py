"""The perception options every command that perceives shares, declared once.

:class:`PerceptionArgs` is the option group of ``rl train``, ``evaluate``, ``level-report``,
``fit-noise`` and ``bench`` (their argument classes inherit it): the detector, the looks, the
camera perception is told, the sensor's and the windows' resolutions, how often it detects, its
latency and the networks' runtime. :meth:`PerceptionArgs.overrides` gives what was chosen as
:func:`rl.spec.resolve_spec`'s keyword arguments; an option left at its default keeps the env
id's own setting (:func:`rl.registry.perception_config_for`).

Light (:mod:`armstrike`'s checks and :mod:`vision.runtime`'s names): the command line imports it.
"""

from __future__ import annotations

from dataclasses import dataclass, fields
from typing import Annotated, Any

from armstrike import UserError, check_at_least, check_choice, check_range, renamed
from vision.runtime import check_runtime

__all__ = ["CALIBRATIONS", "PerceptionArgs", "flag"]

CALIBRATIONS = ("scene", "nominal", "frame")
"""The camera models perception may be told (:data:`rl.perception.config.Calibration`)."""


_FLAGS = {"appearance": "--looks"}
"""The fields whose flag is not their name's."""


def flag(name: str) -> str:
    """A perception option's flag (``"sensor_px"``: ``--sensor-px``; ``"appearance"``: ``--looks``)."""
    return _FLAGS.get(name, f"--{name.replace('_', '-')}")


@dataclass(frozen=True)
class PerceptionArgs:
    """The perception options (see the module docstring)."""

    detector: str | None = None
    """A vision checkpoint folder (or "colour", the colour-threshold stand-in) for the perceiving
    envs (detector and tracker modes)."""
    appearance: Annotated[str | None, renamed("looks", "--appearance")] = None
    """The perceiving envs' looks at reset: a preset of sim.randomization ("none", "light",
    "full": textures, light, camera pose and FOV, distractors) or a JSON config file; None: the
    detector's own training-set config (from its checkpoint; "none" for --detector colour)."""
    calibration: str | None = None
    """The camera perception is told: "scene" (fitted to the table's markers at each reset),
    "nominal" (the rig's, the stress case) or "frame" (the exact camera); None: the level's own
    (scene where the table has markers)."""
    sensor_px: int = 0
    """The sensor's native resolution: the full frames' ball and bucket (and tracker mode's
    windows) are read again at it (rl.perception.native); 0: the acquisition frame alone."""
    native_detector: str | None = None
    """With --sensor-px and a checkpoint: the network trained at that resolution."""
    native_window_px: int = 64
    """With --sensor-px, tracker mode: the fast path's window side at native resolution, pixels."""
    window_px: int = 32
    """Tracker mode's fast path: once locked, render and detect only a window of this side
    around the predicted ball, pixels (0: the full frame every step)."""
    window_detector: str | None = None
    """Tracker mode: a lighter checkpoint that segments the acquisition frame's windows."""
    detect_every: int = 1
    """Detector mode: detect at every reset and every k-th step (1: every step, the paper's)."""
    latency_frames: int = 0
    """Perception latency: 1 gives each observation the estimate from the previous frame."""
    pixels_px: int = 64
    """The pixels source (-Pixels-v0 ids): the side of the frame the policy sees, pixels."""
    jump_gate_m: float = 0.05
    """Detector mode: hold back a ball read this far from the last one taken (metres) until 3
    reads confirm it (rl.perception.config.JUMP_M); 0: no gate, every read taken."""
    backend: str = "auto"
    """The networks' runtime: torch, onnxruntime, openvino, openvino-int8, onnxruntime-int8, or
    "auto" (the fastest whose accuracy holds, measured on this CPU and cached; vision.runtime)."""

    def __post_init__(self) -> None:
        if self.calibration is not None:
            check_choice("--calibration", self.calibration, CALIBRATIONS)
        check_at_least("--sensor-px", self.sensor_px, 0, hint="or 0: the acquisition frame alone")
        check_at_least("--native-window-px", self.native_window_px)
        check_at_least("--window-px", self.window_px, 0, hint="or 0: the full frame every step")
        check_at_least("--detect-every", self.detect_every)
        check_choice("--latency-frames", self.latency_frames, (0, 1))
        check_runtime(self.backend, "--backend")
        check_at_least("--pixels-px", self.pixels_px, 36, high=256,
                       hint="36 to 256: the policy's CNN needs 36 pixels")
        check_range("--jump-gate-m", self.jump_gate_m, 0.0, 1.0, hint="metres; 0: no gate")

    def overrides(self) -> dict[str, Any]:
        """The perception settings chosen, as :func:`rl.spec.resolve_spec`'s keyword arguments
        (its ``detector`` apart): the options not at their defaults, so that the rest stay the
        env id's own."""
        given = {f.name: getattr(self, f.name) for f in fields(PerceptionArgs) if f.name != "detector"
                 and getattr(self, f.name) != f.default}
        if "backend" in given:
            given["detector_backend"] = given.pop("backend")
        return given

    def option_words(self) -> list[str]:
        """The perception options given, as command-line words (``["--detector", "D", "--sensor-px",
        "512"]``): what reproduces them."""
        words = []
        for f in fields(PerceptionArgs):
            value = getattr(self, f.name)
            if value != f.default:
                words += [flag(f.name), str(value)]
        return words

    def refuse_perception(self, why: str, fix: str = "drop it", keep: tuple[str, ...] = ()) -> None:
        """Raise :class:`UserError` for the first perception option given (``keep`` aside): ``why``
        says why it does nothing here (``"in oracle mode (BucketStrike-Oracle-v0)"``), ``fix``
        what to do instead."""
        for f in fields(PerceptionArgs):
            if f.name not in keep and getattr(self, f.name) != f.default:
                raise UserError(f"{flag(f.name)} does nothing {why}: {fix}")
