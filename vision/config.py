"""The ``train``, ``benchmark``, ``track-benchmark`` and ``fit-tracker`` command configs (frozen dataclasses; docstrings are ``--help``).

Each checks its values in ``__post_init__`` (:mod:`armstrike.checks`), which tyro runs as it
parses: a value out of range is one line and exit status 2 before any folder is created,
and a config built in code is checked the same way.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Annotated, Literal

from armstrike import UserError, check_at_least, check_choice, check_range, renamed
from vision.runtime import INT8_RUNTIMES, check_runtime

__all__ = ["ENCODERS", "BenchmarkArgs", "FitTrackerArgs", "ParetoArgs", "QuantizeArgs", "TrackBenchmarkArgs", "DetectorTrainArgs"]


ENCODERS = ("resnet18", "mobilenet_v2")
"""The UNet's encoders: ResNet18 (the paper's) and MobileNetV2 (a lighter window network)."""


def _optional_count(name: str, value: int | None, low: int = 1) -> None:
    """A count that may be left out (None: all, or the default)."""
    if value is not None:
        check_at_least(name, value, low)


@dataclass(frozen=True)
class DetectorTrainArgs:
    """Train the ResNet18-UNet on a dataset; checkpoints each epoch and the best by val mIoU."""

    data: Path | None = None
    """Training dataset folder (made by python -m datagen render). Required unless --resume."""
    val: Path | None = None
    """Validation dataset folder (frames or sequences); default: hold out --val-fraction of --data."""
    extra_data: tuple[Path, ...] = ()
    """More training datasets, added to --data's training frames: frame datasets or sequence
    datasets (python -m datagen render-seq: strikes, the arm over the ball, blur)."""
    seq_stride: int = 3
    """From a sequence dataset in --extra-data, train on every N-th frame of each episode."""
    out: Path = Path("runs/vision/run")
    """Run folder: config.json, epochs/, best/, last/, history.jsonl, tb/ (TensorBoard).
    A new or empty one: a run already there takes --resume or --overwrite."""
    resume: Path | None = None
    """Continue the run in this folder exactly where its last epoch ended (its config is used)."""
    overwrite: bool = False
    """Replace the earlier run of `vision train` in --out: delete everything in it first.
    Without it such a folder is refused (and one holding anything else always is)."""
    init: Annotated[Path | None, renamed("init-from", "--init")] = None
    """Start from the weights of this checkpoint or run folder (fine-tuning); optimizer starts afresh."""
    epochs: int = 10
    """Number of passes over the training frames."""
    stop_after: int | None = None
    """Stop after this many epochs in total (the schedule still spans --epochs); --resume goes on."""
    batch_size: int = 16
    """Frames per optimisation step."""
    image_size: int | None = None
    """Network input size, pixels (square); default: the dataset's resolution."""
    encoder: str = "resnet18"
    """The UNet's encoder: resnet18 (the paper's) or mobilenet_v2 (a lighter window network)."""
    decoder_channels: tuple[int, ...] | None = None
    """The decoder's widths, one per encoder stage used (e.g. 64 32 16 8 8 at depth 5: about a
    quarter of the default's cost on a full frame); None: 256 128 64 32 16, cut to the depth."""
    encoder_depth: int = 5
    """Encoder stages the UNet uses, 3 to 5: 5 is the paper's network; 4 or 3 is a lighter
    one for the tracker's windows (rl's PerceptionConfig.window_detector), trained with --crop 32."""
    crop: int | None = None
    """Train on random square crops of this size (multiple of 32; 40 % around the ball, 20 % around the
    bucket); whole frames at val."""
    max_frames: int | None = None
    """Use only the first N training frames (quick runs)."""
    val_fraction: float = 0.1
    """Fraction of --data held out for validation when --val is not given."""
    seed: int = 0
    """Seed of initialisation, shuffling and augmentation."""
    lr: float = 3e-3
    """Peak learning rate (AdamW)."""
    weight_decay: float = 1e-4
    """AdamW weight decay."""
    schedule: Literal["onecycle", "cosine"] = "onecycle"
    """Learning-rate schedule over all steps."""
    dice_weight: float = 1.0
    """Weight of the Dice loss."""
    focal_weight: float = 1.0
    """Weight of the focal loss."""
    augment: float = 1.0
    """Strength of the photometric augmentation, 0 (off) to 1."""
    device: str = "auto"
    """auto (CUDA if present, else CPU), cpu or cuda[:N]."""
    bf16: bool = True
    """bf16 autocast where the device supports it."""
    threads: int | None = None
    """torch CPU threads; default: torch's choice."""
    tensorboard: bool = True
    """Write TensorBoard logs under OUT/tb."""
    keep_epochs: bool = True
    """Keep every epoch's weights under OUT/epochs/ (about 57 MB each)."""

    def __post_init__(self) -> None:
        if self.data is None and self.resume is None:
            raise UserError("--data is required (a dataset folder), unless you pass --resume RUN")
        if self.resume is not None and self.overwrite:
            raise UserError("pass --resume RUN (continue the run there) or --overwrite (replace the run in --out), "
                            "not both")
        check_at_least("--seq-stride", self.seq_stride, hint="1 trains on every frame")
        check_at_least("--epochs", self.epochs)
        _optional_count("--stop-after", self.stop_after)
        check_at_least("--batch-size", self.batch_size)
        _optional_count("--image-size", self.image_size, 32)
        if (self.image_size or 32) % 32:
            raise UserError(f"--image-size {self.image_size} must be a multiple of 32 (the UNet's stride)")
        check_choice("--encoder", self.encoder, ENCODERS)
        if self.encoder_depth not in (3, 4, 5):
            raise UserError(f"--encoder-depth {self.encoder_depth}: use 3, 4 or 5")
        if self.decoder_channels is not None and (len(self.decoder_channels) != self.encoder_depth
                                                  or min(self.decoder_channels) < 1):
            raise UserError(f"--decoder-channels {' '.join(map(str, self.decoder_channels))}: give "
                            f"{self.encoder_depth} positive widths, one per encoder stage (--encoder-depth)")
        if self.crop is not None and (self.crop < 32 or self.crop % 32 or self.crop > (self.image_size or 10**6)):
            raise UserError(f"--crop {self.crop} must be a multiple of 32, at most the image size")
        _optional_count("--max-frames", self.max_frames)
        check_range("--val-fraction", self.val_fraction, 0.0, 1.0, low_open=True, high_open=True)
        check_at_least("--seed", self.seed, 0)
        check_range("--lr", self.lr, 0.0, low_open=True)
        check_range("--weight-decay", self.weight_decay, 0.0)
        check_range("--dice-weight", self.dice_weight, 0.0)
        check_range("--focal-weight", self.focal_weight, 0.0)
        if self.dice_weight == 0 and self.focal_weight == 0:
            raise UserError("--dice-weight and --focal-weight are both 0: the loss would be 0; give one a weight")
        check_range("--augment", self.augment, 0.0, 1.0)
        _optional_count("--threads", self.threads)


@dataclass(frozen=True)
class BenchmarkArgs:
    """Measure a checkpoint on a held-out test set: IoU, detection, pixel/world errors, latency."""

    checkpoint: Annotated[Path, renamed("detector", "--checkpoint")]
    """Run folder (its best/) or checkpoint folder holding detector.json and model.safetensors."""
    data: Path
    """Test dataset folder (render it with another seed than the training set)."""
    out: Path = Path("runs/vision/benchmark")
    """Report folder: report.md, metrics.json and plots."""
    max_frames: int | None = None
    """Use only the first N test frames."""
    batch_size: int = 16
    """Frames per forward pass for the accuracy pass."""
    device: str = "auto"
    """auto (CUDA if present, else CPU), cpu or cuda[:N]."""
    latency: bool = True
    """Measure latency (fp32, bf16 where native, batch 1 and 8)."""
    latency_onnx: bool = True
    """Time ONNX Runtime beside torch too (on the CPU; exports CKPT/model.onnx on first use)."""
    latency_repeats: int = 30
    """Timed calls per latency setting (after warm-up)."""
    gallery: int = 12
    """Worst frames shown in the gallery."""
    threads: int | None = None
    """torch CPU threads; default: torch's choice (1 is faster on a crowded machine)."""
    visible_fraction: float = 0.5
    """A ball counts as 'should be found' when at least this fraction of it is visible."""
    runtimes: tuple[str, ...] = ()
    """Also measure the ball's and the bucket's world errors under each of these runtimes
    (torch, onnxruntime, openvino, openvino-int8, onnxruntime-int8) beside torch's fp32, and
    whether each stays within the int8 gate (vision.runtime), and each one's ms a call on 8
    held-out frames (--threads threads, timed in turns); written to OUT/runtimes.json."""

    def __post_init__(self) -> None:
        _optional_count("--max-frames", self.max_frames)
        check_at_least("--batch-size", self.batch_size)
        for name in self.runtimes:
            check_runtime(name, "--runtimes")
            if name == "auto":
                raise UserError("--runtimes auto: name the runtimes to compare (torch onnxruntime openvino "
                                "openvino-int8 onnxruntime-int8)")
        check_at_least("--latency-repeats", self.latency_repeats)
        check_at_least("--gallery", self.gallery, 0)
        _optional_count("--threads", self.threads)
        check_range("--visible-fraction", self.visible_fraction, 0.0, 1.0)


@dataclass(frozen=True)
class QuantizeArgs:
    """Quantise a checkpoint's network to int8 (OpenVINO's by NNCF, ONNX Runtime's QDQ) and gate
    each on held-out frames."""

    checkpoint: Annotated[Path, renamed("detector", "--checkpoint")]
    """Run folder (its best/) or checkpoint folder; the int8 networks go to its int8/."""
    calibration_data: Path
    """Frames of the level the detector serves (its training set): the activations' ranges."""
    data: Path
    """Held-out test frames (the detector benchmark's): fp32 and int8 errors compared on them."""
    calibration_frames: int = 300
    """Calibration frames used (the first N)."""
    crop: int = 128
    """Frames larger than this are calibrated on crops of this side (half around the ball, half
    anywhere), at native scale, as the tracker's windows and reads see them."""
    max_frames: int | None = None
    """Use only the first N held-out frames."""
    batch_size: int = 16
    """Frames per forward pass for the comparison."""
    threads: int | None = None
    """CPU threads; default: torch's choice."""
    seed: int = 0
    """Seed of the crops' placement."""
    runtimes: tuple[str, ...] = INT8_RUNTIMES
    """The int8 networks to make (openvino-int8, onnxruntime-int8): name one alone to skip the
    other (one that fails to quantise, or whose library is missing); int8/ then holds that one."""

    def __post_init__(self) -> None:
        if not self.runtimes:
            raise UserError(f"--runtimes: name at least one int8 runtime ({' '.join(INT8_RUNTIMES)})")
        for name in self.runtimes:
            check_choice("--runtimes", name, INT8_RUNTIMES)
        check_at_least("--calibration-frames", self.calibration_frames)
        check_at_least("--crop", self.crop, 32)
        if self.crop % 32:
            raise UserError(f"--crop {self.crop} must be a multiple of 32 (the UNet's stride)")
        _optional_count("--max-frames", self.max_frames)
        check_at_least("--batch-size", self.batch_size)
        _optional_count("--threads", self.threads)
        check_at_least("--seed", self.seed, 0)


@dataclass(frozen=True)
class ParetoArgs:
    """Tabulate detectors' world error against their cost in the loop, per runtime; mark the Pareto front."""

    checkpoints: Annotated[tuple[Path, ...], renamed("detectors", "--checkpoints")]
    """Run or checkpoint folders (encoders, depths, decoders and frame sizes to compare)."""
    data: tuple[Path, ...]
    """Held-out datasets; each checkpoint is measured on the one of its frame size."""
    out: Path
    """Output folder (pareto.md, pareto.json)."""
    doc: Path | None = None
    """Also write the table into this markdown page, between its pareto markers."""
    window_px: int = 64
    """A network larger than the acquisition frame is timed on windows of this side (native pixels)."""
    batch: int = 8
    """Inputs per call (a worker's envs)."""
    max_frames: int | None = 200
    """Held-out frames per accuracy measurement (the first N)."""
    budget_s: float = 1.0
    """Seconds of timed calls per runtime (at least 7 calls each, in turns)."""

    def __post_init__(self) -> None:
        if not self.checkpoints:
            raise UserError("--detectors: give at least one run or checkpoint folder")
        if not self.data:
            raise UserError("--data: give the held-out dataset of each checkpoint's frame size")
        check_at_least("--window-px", self.window_px, 32)
        if self.window_px % 32:
            raise UserError(f"--window-px {self.window_px} must be a multiple of 32 (the UNet's stride)")
        check_at_least("--batch", self.batch)
        _optional_count("--max-frames", self.max_frames)
        check_range("--budget-s", self.budget_s, 0.0, 60.0, low_open=True)



@dataclass(frozen=True)
class TrackBenchmarkArgs:
    """Run the 3-D ball tracker over strike episodes: position/velocity error by phase, outcome, continuity."""

    checkpoint: Annotated[str, renamed("detector", "--checkpoint")]
    """Detector run or checkpoint folder, or the word truth (ground-truth masks through the same geometry)."""
    data: Path
    """Sequence dataset folder (made by python -m datagen render-seq)."""
    out: Path = Path("runs/vision/track_benchmark")
    """Report folder: report.md, metrics.json, episodes.jsonl, frames.jsonl and plots."""
    max_episodes: int | None = None
    """Use only the first N episodes."""
    batch_size: int = 32
    """Frames per forward pass (an episode's frames, in order)."""
    device: str = "auto"
    """auto (CUDA if present, else CPU), cpu or cuda[:N]."""
    threads: int | None = None
    """torch CPU threads; default: torch's choice (1 is faster on a crowded machine)."""
    gallery: int = 6
    """Worst episodes (by largest 3-D error) shown in worst.png."""
    window_px: int = 0
    """The fast path: once the track is locked, see only a square of this side around the
    predicted ball (cut from the frame, as rl's tracker mode renders it), one frame at a time;
    0: every full frame, in batches."""
    window_checkpoint: Annotated[Path | None, renamed("window-detector", "--window-checkpoint")] = None
    """With --window-px: a lighter network for the windows (vision train --encoder-depth 3 --crop 32)."""
    tracker_noise: Literal["checkpoint", "truth"] = "checkpoint"
    """The tracker's measurement noise: "checkpoint" (its tracker.json from python -m vision
    fit-tracker, if it has one) or "truth" (the ground-truth masks' defaults)."""

    def __post_init__(self) -> None:
        _optional_count("--max-episodes", self.max_episodes)
        check_at_least("--batch-size", self.batch_size)
        _optional_count("--threads", self.threads)
        check_at_least("--gallery", self.gallery, 0)
        check_at_least("--window-px", self.window_px, 0, hint="0 sees every full frame")
        if self.window_checkpoint is not None and (not self.window_px or self.checkpoint == "truth"):
            raise UserError("--window-detector segments the fast path's windows: give --window-px and a --detector")


@dataclass(frozen=True)
class FitTrackerArgs:
    """Fit the tracker's measurement noise to a detector (vs the true masks) and write CHECKPOINT/tracker.json."""

    checkpoint: Annotated[Path, renamed("detector", "--checkpoint")]
    """Detector run or checkpoint folder; its tracker.json is (re)written."""
    data: Path
    """Sequence dataset the detector was not trained on (python -m datagen render-seq)."""
    stride: int = 2
    """Use every N-th frame of each episode."""
    max_episodes: int | None = None
    """Use only the first N episodes."""
    device: str = "auto"
    """auto (CUDA if present, else CPU), cpu or cuda[:N]."""
    threads: int | None = None
    """torch CPU threads; default: torch's choice."""

    def __post_init__(self) -> None:
        check_at_least("--stride", self.stride)
        _optional_count("--max-episodes", self.max_episodes)
        _optional_count("--threads", self.threads)
