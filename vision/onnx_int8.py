"""The Detector's network in int8 under ONNX Runtime (backend ``"onnxruntime-int8"``).

:func:`quantize_qdq` quantises the checkpoint's fp32 ONNX export with ONNX Runtime's own
static quantisation: ``quant_pre_process`` (symbolic shape inference and graph cleanup), then
``quantize_static`` in the QDQ format, weights int8 per output channel, activations uint8 with
min-max ranges calibrated on the same inputs as OpenVINO's int8 network
(:func:`vision.quantize.calibration_inputs`). ``python -m vision quantize`` gates it like the
OpenVINO one and writes it with it, as a unit, to ``CKPT/int8/model_qdq.onnx``; its verdict is
the record's :data:`ORT_INT8` entry (:mod:`vision.runtime`).

ONNX Runtime's quantiser rather than NNCF's ONNX backend: its QDQ placement is the one ONNX
Runtime's CPU provider fuses into integer kernels (it drops the ReLUs into the quantised
convolutions' ranges; NNCF's ONNX model keeps them, and ran batches of eight 128 px frames
about a fifth slower under ONNX Runtime on this project's AMD EPYC), and it needs only
onnxruntime, which the runtime needs anyway.

:func:`load_onnx_int8` reads the file with :class:`OnnxInt8Network`, the fp32 runtime's
:class:`vision.onnx_backend.OnnxNetwork` (one intra-op thread where asked, as the other
runtimes), and refuses a file quantised from other weights: the file carries the weights'
SHA-256 in its metadata, and the int8 record names the file's own SHA-256, which ties that
label to it (:func:`vision.int8_record.int8_files_refusal`; a record written before
records named the files is refused: quantise again). On a CPU without VNNI, ONNX Runtime's
uint8 x int8 kernels may saturate where a VNNI CPU's do not: the gate's figures are those of
the CPU named in the record.
"""

from __future__ import annotations

import shutil
import tempfile
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from armstrike import UserError
from vision.hashing import WEIGHTS_NAME
from vision.int8_record import INT8_DIR, int8_files_refusal
from vision.onnx_backend import WEIGHTS_KEY, OnnxNetwork

__all__ = ["ORT_INT8", "ORT_INT8_NAME", "OnnxInt8Network", "load_onnx_int8", "quantize_qdq"]

ORT_INT8 = "onnxruntime-int8"
"""The runtime's name, and its entry in the int8 gate record (``CKPT/int8/int8.json``)."""
ORT_INT8_NAME = "model_qdq.onnx"
"""The QDQ int8 network's file inside the checkpoint's int8 folder."""
QUANTISER = {"tool": "onnxruntime.quantization.quantize_static", "format": "QDQ", "weights": "int8, per channel",
             "activations": "uint8", "calibration": "MinMax"}
"""How :func:`quantize_qdq` quantises, as its record says."""


def _fix(folder: Path) -> str:
    return (f"quantise it: python -m vision quantize --detector {folder} --calibration-data TRAIN_FRAMES "
            "--data TEST_FRAMES")


class OnnxInt8Network(OnnxNetwork):
    """The QDQ int8 network under ONNX Runtime (CPU), called like the torch network.

    Args:
        path: the ``model_qdq.onnx`` file.
        threads: intra-op threads, as :class:`vision.onnx_backend.OnnxNetwork`'s.
    """

    precision = "int8"
    """What the network computes in (as :class:`vision.openvino_backend.OpenVinoNetwork`'s label)."""

    def __init__(self, path: Path, threads: int | None = None) -> None:
        try:
            super().__init__(path, threads)
        except UserError as exc:  # its fix is the fp32 export's: this file is quantised, not exported
            cause = exc.__cause__
            if cause is None or isinstance(cause, ImportError):  # onnxruntime is missing: that line stands
                raise
            first = str(cause).strip().splitlines()[0] if str(cause).strip() else type(cause).__name__
            raise UserError(f"cannot load {path} with onnxruntime ({first}): {_fix(Path(path).parents[1])}") from exc

    @property
    def recorded_sha256(self) -> str | None:
        """The hash of the weights the file was quantised from (None: none recorded)."""
        return self.session.get_modelmeta().custom_metadata_map.get(WEIGHTS_KEY)


def load_onnx_int8(folder: Path, weights_sha256: str, threads: int | None = None) -> OnnxInt8Network:
    """The int8 network :func:`quantize_qdq` made for the checkpoint ``folder``
    (``folder/int8/model_qdq.onnx``), under ONNX Runtime.

    Args:
        folder: the checkpoint folder (``model.safetensors``, ``int8/``).
        weights_sha256: the hash of the checkpoint's weights as they were loaded (what
            :func:`vision.checkpoint.load_model_state` returns).
        threads: as :class:`OnnxInt8Network`'s.

    Raises:
        UserError: onnxruntime is missing; no such file, one that does not load, one that is
            not the file the int8 record names, or one quantised from other weights (the fix:
            ``python -m vision quantize``).
    """
    path = Path(folder) / INT8_DIR / ORT_INT8_NAME
    if not path.is_file():
        raise UserError(f"{folder}: no {ORT_INT8} network ({INT8_DIR}/{ORT_INT8_NAME}): {_fix(folder)}")
    refusal = int8_files_refusal(folder, (ORT_INT8_NAME,))
    if refusal is not None:
        raise UserError(f"{refusal}: {_fix(folder)}")
    net = OnnxInt8Network(path, threads)
    if net.recorded_sha256 != weights_sha256:
        raise UserError(f"{path} was quantised from other weights than {Path(folder) / WEIGHTS_NAME}: {_fix(folder)}")
    return net


class _Reader:
    """ONNX Runtime's calibration data reader over the inputs, one a step (its
    ``CalibrationDataReader`` takes any object with ``get_next``)."""

    def __init__(self, inputs: Sequence[np.ndarray]) -> None:
        self._it = iter(inputs)

    def get_next(self) -> dict[str, np.ndarray] | None:
        x = next(self._it, None)
        return None if x is None else {"image": x}


def quantize_qdq(source: Path, calibration: Sequence[np.ndarray], out: Path, weights_sha256: str) -> Path:
    """ONNX Runtime's static QDQ int8 quantisation of an fp32 ONNX network (:data:`QUANTISER`).

    Args:
        source: the checkpoint's fp32 export (:func:`vision.onnx_backend.verified_onnx`).
        calibration: normalised float32 inputs ``(n, 3, h, w)``, each one calibration step
            (the activations' min-max ranges).
        out: the ``.onnx`` file to write (its folder holds the pre-processed model meanwhile).
        weights_sha256: the weights' hash, recorded in the file's metadata.

    Returns:
        ``out``: run it with :class:`OnnxInt8Network`.

    Raises:
        UserError: onnxruntime or onnx is missing.
    """
    try:
        import onnx
        from onnxruntime import quantization as q
        from onnxruntime.quantization.shape_inference import quant_pre_process
    except ImportError as exc:
        raise UserError("onnxruntime-int8 needs onnxruntime and onnx: pip install onnxruntime onnx "
                        "(the dev extra has them)") from exc
    work = Path(tempfile.mkdtemp(dir=Path(out).parent, prefix=".qdq."))
    try:
        pre = work / "pre.onnx"
        quant_pre_process(str(source), str(pre))
        q.quantize_static(str(pre), str(out), _Reader(calibration), quant_format=q.QuantFormat.QDQ,
                          per_channel=True, activation_type=q.QuantType.QUInt8, weight_type=q.QuantType.QInt8,
                          calibrate_method=q.CalibrationMethod.MinMax)
    finally:
        shutil.rmtree(work, ignore_errors=True)
    proto: Any = onnx.load(str(out))
    for entry in list(proto.metadata_props):
        if entry.key == WEIGHTS_KEY:
            proto.metadata_props.remove(entry)
    entry = proto.metadata_props.add()
    entry.key, entry.value = WEIGHTS_KEY, weights_sha256
    onnx.save(proto, str(out))
    return Path(out)
