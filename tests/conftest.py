"""Shared test set-up: offline, quiet, deterministic."""

from __future__ import annotations

import atexit
import os
import shutil
import tempfile

os.environ.setdefault("NO_ALBUMENTATIONS_UPDATE", "1")
# The runtime decisions and ONNX exports a run caches (vision.runtime, vision.onnx_backend)
# go to a folder of this session's, not the user's cache.
os.environ["XDG_CACHE_HOME"] = tempfile.mkdtemp(prefix="armstrike-test-cache-")
atexit.register(shutil.rmtree, os.environ["XDG_CACHE_HOME"], ignore_errors=True)  # CI shares the disk
# SB3 makes a log folder (/tmp/SB3-DATE) for every model that learns without one: this session's, removed after
os.environ["SB3_LOGDIR"] = tempfile.mkdtemp(prefix="armstrike-test-sb3-")
atexit.register(shutil.rmtree, os.environ["SB3_LOGDIR"], ignore_errors=True)
os.environ.setdefault("HF_HUB_OFFLINE", "1")
os.environ.setdefault("MPLBACKEND", "Agg")

from hypothesis import HealthCheck, settings  # noqa: E402

settings.register_profile(
    "ci", max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow]
)
settings.load_profile("ci")
