"""The network's runtimes, the int8 gate, and which runtimes can run a checkpoint here.

The runtimes (:data:`RUNTIMES`): ``torch`` (bf16 where the CPU runs it natively, fp32
elsewhere), ``onnxruntime`` (fp32), ``openvino`` (fp32), ``openvino-int8`` (NNCF's
post-training int8, :mod:`vision.openvino_backend`) and ``onnxruntime-int8`` (ONNX Runtime's
static QDQ int8, :mod:`vision.onnx_int8`).

- **The int8 gate.** An int8 network is a candidate only where its ball and bucket world
  errors on the detector benchmark's held-out frames stay within :data:`GATE_MEDIAN_MM`
  (median) and :data:`GATE_P95_MM` (p95) of fp32's, either way: :func:`vision.quantize.runtime_errors`
  measures them, :func:`gate` decides, ``python -m vision quantize`` writes each int8 network's
  verdict beside them (:mod:`vision.int8_record`; a record without ONNX Runtime's entry, written
  before it, admits no onnxruntime-int8), and ``python -m vision benchmark --runtimes ...``
  prints the same comparison for every runtime.
- **The pick.** :func:`vision.autotune.pick_runtime` times each candidate on the input the loop runs (a
  batch of windows, or full frames) on the threads it will have, and takes the fastest.
  The decision is cached by CPU model, ISA caps, weights hash, int8 record, input shape,
  threads and library versions (``$XDG_CACHE_HOME/armstrike/runtime/``), so a run's
  workers and its next runs reuse it; the reason is returned to be printed.
"""

from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np

from armstrike import check_choice
from vision.int8_record import int8_admitted

__all__ = ["GATE_MEDIAN_MM", "GATE_P95_MM", "INT8_RUNTIMES", "RUNTIMES", "candidates", "check_runtime", "gate"]

RUNTIMES = ("torch", "onnxruntime", "openvino", "openvino-int8", "onnxruntime-int8")
"""The Detector's network runtimes (``Detector.load(..., backend=...)``)."""
GATE_MEDIAN_MM = 0.1
"""An int8 network's ball and bucket median world errors may differ from fp32's by at most this, mm."""
GATE_P95_MM = 0.3
"""Likewise for the p95 world errors, mm."""
_MODULE = {"onnxruntime": "onnxruntime", "openvino": "openvino", "openvino-int8": "openvino",
           "onnxruntime-int8": "onnxruntime"}
INT8_RUNTIMES = ("openvino-int8", "onnxruntime-int8")
"""The int8 runtimes: ``python -m vision quantize`` makes their networks, and the gate admits each."""


def gate(fp32: dict[str, dict[str, float]], other: dict[str, dict[str, float]]) -> tuple[bool, dict[str, float]]:
    """Whether ``other``'s errors (:func:`vision.quantize.runtime_errors`) stay within the gate of ``fp32``'s,
    either way (a network that reads far better than fp32 on these frames is not the same
    network either); and each difference, mm (``ball_median``, ``ball_p95``, ``bucket_median``,
    ``bucket_p95``; negative: smaller than fp32's). A NaN figure (nothing found) fails."""
    excess = {f"{what}_{stat}": float(other[f"{what}_mm"][stat] - fp32[f"{what}_mm"][stat])
              for what in ("ball", "bucket") for stat in ("median", "p95")}
    bound = {"median": GATE_MEDIAN_MM, "p95": GATE_P95_MM}
    ok = all(np.isfinite(v) and abs(v) <= bound[k.rsplit("_", 1)[1]] for k, v in excess.items())
    return ok, excess


def candidates(folder: Path, weights_sha256: str) -> tuple[list[str], list[str]]:
    """The runtimes that can run ``folder``'s network here (a checkpoint folder), and why each
    other one cannot: its library is not installed, or (int8) no network of these weights
    passed the gate. ``weights_sha256``: the folder's checked weights hash
    (:attr:`vision.checkpoint.Checkpoint.weights_sha256`)."""
    out, why = ["torch"], []
    for name in RUNTIMES[1:]:
        if importlib.util.find_spec(_MODULE[name]) is None:
            why.append(f"{name}: {_MODULE[name]} is not installed")
            continue
        if name in INT8_RUNTIMES:
            ok, reason = int8_admitted(folder, name, weights_sha256)
            if not ok:
                why.append(f"{name}: {reason}")
                continue
        out.append(name)
    return out, why


def check_runtime(name: str, option: str = "--backend") -> str:
    """``name`` if it is a runtime (or ``"auto"``); else one clear :class:`UserError`."""
    return check_choice(option, name, ("auto", *RUNTIMES))
