"""The Detector's network under OpenVINO, in fp32 and in int8 (NNCF post-training quantisation).

:class:`OpenVinoNetwork` runs a network on OpenVINO's CPU plugin and looks, to
:meth:`vision.Detector.segment`, like the torch network: a callable from a normalised
``(N, 3, H, W)`` tensor to logits. Batch, height and width stay dynamic, so one compiled
network serves full frames and the tracker's windows of every batch size.

- fp32 (backend ``"openvino"``) reads the checkpoint's ONNX export, the one
  :func:`vision.onnx_backend.verified_onnx` checks against the weights' hash.
- int8 (backend ``"openvino-int8"``) reads ``CKPT/int8/model.xml``, which
  :func:`quantize_int8` makes and :func:`save_int8` writes (``python -m vision quantize``): NNCF's post-training
  quantisation of that fp32 network, its activation ranges calibrated on frames of the
  level the detector was trained for. The folder also holds ``int8.json``, the gate
  record: the weights' hash, the calibration set, the ball's and the bucket's world
  errors of fp32 and int8 on the detector benchmark's held-out frames
  (:mod:`vision.runtime`), and the SHA-256 of each of the folder's networks' files
  (``files``). ONNX Runtime's int8 network (:mod:`vision.onnx_int8`) is written into the
  same folder, as a unit.

An int8 network is used only when its files are the ones the record names
(:func:`vision.int8_record.int8_files_refusal`) and the weights' hash it carries (in ``model.xml``'s rt_info,
``model_qdq.onnx``'s metadata) is the checkpoint's: a label alone can be carried by any
file, the record ties it. A folder of other weights, or files swapped in, is refused
(quantise again), and so is a record written before records named the files: it ties
nothing but a label to the weights.

openvino and nncf are optional dependencies (the ``dev`` extra installs them); without
them, asking for the backend is one clear error.
"""

from __future__ import annotations

import os
import shutil
import tempfile
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import torch

from armstrike import UserError, file_sha256, write_json
from vision.hashing import WEIGHTS_NAME
from vision.int8_record import INT8_DIR, INT8_RECORD, OPENVINO_FILES, int8_files_refusal
from vision.int8_record import OPENVINO_XML as _XML
from vision.onnx_backend import verified_onnx

__all__ = ["OpenVinoNetwork", "load_openvino", "quantize_int8", "save_int8"]

_OV_MISSING = ("the openvino backends need openvino: pip install openvino (the dev extra has it), "
               "or use the torch or onnxruntime backend")
_NNCF_MISSING = "int8 quantisation needs nncf: pip install nncf (the dev extra has it)"


def _ov() -> Any:
    try:
        import openvino
    except ImportError as exc:
        raise UserError(_OV_MISSING) from exc
    return openvino


def _threads(threads: int | None) -> int:
    return int(threads or torch.get_num_threads())


class OpenVinoNetwork:
    """A network compiled by OpenVINO for the CPU, called like the torch network.

    Args:
        model: an ``openvino.Model`` (read from an ONNX or IR file, or quantised).
        threads: inference threads (None: ``torch.get_num_threads()``, so that the
            ``threads`` of :meth:`vision.Detector.load` applies to every backend).
        precision: what the network computes in, ``"fp32"`` or ``"int8"`` (its label).
        path: the file it was read from.
    """

    def __init__(self, model: Any, threads: int | None = None, precision: str = "fp32",
                 path: Path | None = None) -> None:
        ov = _ov()
        config = {"INFERENCE_NUM_THREADS": _threads(threads), "NUM_STREAMS": 1, "PERFORMANCE_HINT": "LATENCY",
                  "INFERENCE_PRECISION_HINT": "f32",  # never bf16 behind our back (AMX CPUs)
                  "ENABLE_CPU_PINNING": False}  # each env worker has its own network: pinned, they shared a core
        self.compiled = ov.Core().compile_model(model, "CPU", config)
        self.request = self.compiled.create_infer_request()
        self.precision, self.path = precision, path

    def __call__(self, x: torch.Tensor) -> torch.Tensor:
        """Logits ``(N, C, H, W)`` float32 of a normalised input ``(N, 3, H, W)``."""
        arr = np.ascontiguousarray(x.detach().float().cpu().numpy())
        out = self.request.infer({0: arr}, share_inputs=True)
        return torch.from_numpy(np.array(out[self.compiled.output(0)]))


def _weights_key(model: Any) -> str | None:
    try:
        return str(model.get_rt_info(["armstrike", "weights_sha256"]).astype(str))
    except Exception:  # noqa: BLE001 - OpenVINO raises its own types for a missing key
        return None


def load_openvino(folder: Path, model: torch.nn.Module, input_size: tuple[int, int], weights_sha256: str,
                  threads: int | None = None, int8: bool = False) -> OpenVinoNetwork:
    """The checkpoint's network under OpenVINO: fp32 from its verified ONNX export, or the
    int8 network :func:`quantize_int8` wrote into ``folder/int8``, its files checked against
    the record (:func:`vision.int8_record.int8_files_refusal`) and the weights' hash it carries against theirs.

    Args:
        folder: the checkpoint folder.
        model: the network loaded from it (CPU), exported to ONNX if need be.
        input_size: ``(width, height)`` of its input, pixels.
        weights_sha256: the hash of the weights ``model`` was loaded from (what
            :func:`vision.checkpoint.load_model_state` returns).
        threads: as :class:`OpenVinoNetwork`'s.
        int8: the int8 network, not fp32.

    Raises:
        UserError: openvino is missing; for int8, no int8 network, one of other weights, or
            files other than its record names.
    """
    ov = _ov()
    if int8:
        net, path = _int8_network(ov, Path(folder), weights_sha256)
    else:
        path = verified_onnx(folder, model, input_size, weights_sha256)
        net = ov.Core().read_model(str(path))
    return OpenVinoNetwork(net, threads, "int8" if int8 else "fp32", path)


def _int8_network(ov: Any, folder: Path, weights_sha256: str) -> tuple[Any, Path]:
    """The int8 network :func:`quantize_int8` wrote into ``folder/int8`` and its ``model.xml``,
    its files checked against the record and the weights' hash it carries against ``weights_sha256``."""
    path = folder / INT8_DIR / _XML
    fix = (f"quantise it: python -m vision quantize --detector {folder} --calibration-data TRAIN_FRAMES "
           "--data TEST_FRAMES")
    if not path.is_file():
        raise UserError(f"{folder}: no int8 network ({INT8_DIR}/{_XML}): {fix}")
    refusal = int8_files_refusal(folder, OPENVINO_FILES)
    if refusal is not None:
        raise UserError(f"{refusal}: {fix}")
    try:
        net = ov.Core().read_model(str(path))
    except Exception as exc:  # noqa: BLE001 - OpenVINO raises its own types
        raise UserError(f"cannot read {path} with openvino ({str(exc).strip().splitlines()[0]}): {fix}") from exc
    if _weights_key(net) != weights_sha256:
        raise UserError(f"{path} was quantised from other weights than {folder / WEIGHTS_NAME}: {fix}")
    return net, path


def _replace_folder(tmp: Path, dest: Path) -> None:
    """Put the finished folder ``tmp`` at ``dest``, the old one (if any) removed only after."""
    old = dest.with_name(f".{dest.name}.old")
    shutil.rmtree(old, ignore_errors=True)
    if dest.exists():
        os.replace(dest, old)
    os.replace(tmp, dest)
    shutil.rmtree(old, ignore_errors=True)


def quantize_int8(folder: Path, model: torch.nn.Module, input_size: tuple[int, int],
                  calibration: Sequence[np.ndarray], weights_sha256: str) -> Any:
    """NNCF's post-training int8 quantisation of the checkpoint's network (in memory).

    Args:
        folder: the checkpoint folder (``model.safetensors``, its ONNX export).
        model: the network loaded from it (CPU), exported to ONNX if need be.
        input_size: ``(width, height)`` of its input, pixels.
        calibration: normalised float32 inputs ``(n, 3, h, w)``, each one calibration step
            (NNCF's statistics of the activations' ranges).
        weights_sha256: the weights' hash, recorded in the quantised network.

    Returns:
        The quantised ``openvino.Model``: run it with :class:`OpenVinoNetwork`, keep it with
        :func:`save_int8`.
    """
    ov = _ov()
    try:
        import nncf
    except ImportError as exc:
        raise UserError(_NNCF_MISSING) from exc
    fp32 = ov.Core().read_model(str(verified_onnx(folder, model, input_size, weights_sha256)))
    quantised = nncf.quantize(fp32, nncf.Dataset(list(calibration)), subset_size=len(calibration))
    quantised.set_rt_info(weights_sha256, ["armstrike", "weights_sha256"])
    return quantised


def save_int8(folder: Path, quantised: Any | None, record: dict[str, Any],
              files: Mapping[str, Path] | None = None) -> Path:
    """Write ``folder/int8``: the quantised network, the other int8 networks' ``files`` (the
    name each has there: the file now, moved in) and the gate record (``int8.json``), which
    names each of the folder's files by its SHA-256 (its ``files``).

    The folder is written whole under a temporary name, then renamed over any earlier one.
    ``quantised`` None writes no ``model.xml`` (the OpenVINO network was not made). Returns
    the folder.
    """
    tmp = Path(tempfile.mkdtemp(dir=folder, prefix=f".{INT8_DIR}."))
    try:
        if quantised is not None:
            _ov().save_model(quantised, str(tmp / _XML), compress_to_fp16=False)
        for name, path in (files or {}).items():
            shutil.move(str(path), str(tmp / name))
        record = record | {"files": {p.name: file_sha256(p) for p in sorted(tmp.iterdir())}}
        write_json(tmp / INT8_RECORD, record, indent=1)
        _replace_folder(tmp, Path(folder) / INT8_DIR)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return Path(folder) / INT8_DIR
