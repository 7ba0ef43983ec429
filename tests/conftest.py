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
os.environ.setdefault("HF_HUB_OFFLINE", "1")
os.environ.setdefault("MPLBACKEND", "Agg")

from hypothesis import HealthCheck, settings  # noqa: E402

settings.register_profile(
    "ci", max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow]
)
settings.load_profile("ci")
