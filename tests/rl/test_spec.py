"""rl.spec.resolve_spec: the one place that resolves a run, reads a checkpoint's metadata and the looks."""

from __future__ import annotations

import json
import logging
import pickle
from pathlib import Path

import pytest

from armstrike import UserError
from rl import EnvConfig, resolve_spec
from rl.perception.colour_detector import COLOUR_PRESET
from rl.perception.config import PerceptionConfig
from rl.perception.detectors import DetectorSpec, pick_backend
from rl.spec import resolve_looks
from rl.vec.factory import make_env
from sim.randomization import PRESETS
from tests.rl.conftest import colour_detector
from vision.checkpoint import CHECKPOINT_FORMAT, CHECKPOINT_VERSION, CONFIG_NAME, Checkpoint
from vision.tracking.noise import TRACKER_NOISE_FORMAT, TRACKER_NOISE_NAME

BARE = EnvConfig()
"""A bare config: detector mode with perception=SEEN."""
SEEN = PerceptionConfig(source="detector")


def test_detector_mode_looks_default_to_the_detectors_own_training_set(caplog: pytest.LogCaptureFixture) -> None:
    class Trained:
        randomization = {"preset": "light", "config": {"p_texture": 0.05, "max_distractors": 2}}

    looks, where = resolve_looks(None, Trained.randomization)
    assert looks.p_texture == 0.05 and looks.max_distractors == 2 and "training set" in where
    spec = resolve_spec(BARE, Trained(), perception=SEEN)  # read from the detector object
    assert spec.looks == looks and spec.looks_from == where
    assert resolve_spec(BARE, colour_detector(), perception=SEEN).looks == PRESETS[COLOUR_PRESET]
    assert resolve_spec(BARE, "colour", perception=SEEN).looks == PRESETS[COLOUR_PRESET]
    assert resolve_spec(BARE, "colour", appearance="light", perception=SEEN).looks == PRESETS["light"]  # a choice wins
    with caplog.at_level(logging.WARNING):
        assert resolve_spec(BARE, object(), perception=SEEN).looks == PRESETS["full"]  # an older checkpoint
    assert "does not record" in caplog.text


def test_a_checkpoints_metadata_is_read_without_loading_its_network(tmp_path: Path) -> None:
    ckpt = tmp_path / "vision" / "best"  # a run folder: its best/ checkpoint
    ckpt.mkdir(parents=True)
    (ckpt / CONFIG_NAME).write_text(json.dumps({  # no weights at all: nothing loads them
        "format": CHECKPOINT_FORMAT, "format_version": CHECKPOINT_VERSION,
        "randomization": {"preset": "light", "config": {"p_texture": 0.2}}}))
    (ckpt / TRACKER_NOISE_NAME).write_text(json.dumps({"format": TRACKER_NOISE_FORMAT,
                                                       "fields": {"sigma_uv_px": 0.7}}))
    spec = resolve_spec("BucketStrikeAim-Tracker-v0", tmp_path / "vision", detector_backend="onnxruntime")
    assert spec.looks.p_texture == 0.2 and "training set (light)" in spec.looks_from
    assert spec.detector == DetectorSpec(Checkpoint(tmp_path / "vision", ckpt, {}), "onnxruntime",
                                         native_backend="onnxruntime")  # opened once, here: its config read
    assert str(spec.detector) == str(tmp_path / "vision") and spec.detector.detector.config["format"] == CHECKPOINT_FORMAT
    assert spec.detector.tracker_noise == {"sigma_uv_px": 0.7}
    assert pickle.loads(pickle.dumps(spec)) == spec  # a worker process rebuilds from it


def test_oracle_mode_needs_no_detector_and_draws_no_looks() -> None:
    spec = resolve_spec("BucketStrike-Oracle-v0", "colour", ball_y_range_m=0.05)
    assert spec.detector is None and spec.looks is None and spec.config.ball_y_range_m == 0.05
    given = resolve_spec("BucketStrikeAim-Oracle-v0", looks=PRESETS["full"])  # a perceiving scene, no perception
    assert given.looks is PRESETS["full"] and given.looks_from == "given" and given.detector is None
    env = make_env(given)
    try:
        assert env.unwrapped.looks is not None
    finally:
        env.close()


@pytest.mark.parametrize("call, message", [
    (lambda: resolve_spec("BucketStrike-Detector-v0"), "BucketStrike-Detector-v0 needs detector="),
    (lambda: resolve_spec(BARE, perception=SEEN), "source='detector' needs detector="),
    (lambda: resolve_spec("Nope-v0"), "Nope-v0 is not registered"),
    (lambda: resolve_spec(BARE, "/no/such/ckpt", perception=SEEN), "does not exist"),
    (lambda: resolve_spec(BARE, "colour", window_detector="w", perception=SEEN), "colour stand-in has no network"),
    (lambda: resolve_spec(BARE, "colour", no_such_field=1, perception=SEEN), "is not a setting: use EnvConfig's fields"),
])
def test_what_a_user_gets_wrong_is_one_clear_error(call, message: str) -> None:  # noqa: ANN001
    with pytest.raises(UserError, match=message):
        call()


def test_a_named_backend_is_taken_as_it_is_and_auto_needs_a_checkpoint_to_measure() -> None:
    assert DetectorSpec("ckpt").backend == "auto" and PerceptionConfig().detector_backend == "auto"
    assert pick_backend("torch") == "torch" and pick_backend("onnxruntime", "cpu") == "onnxruntime"
    with pytest.raises(ValueError, match="needs the checkpoint"):
        pick_backend("auto", "cpu")
