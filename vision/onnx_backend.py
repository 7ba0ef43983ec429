"""The Detector's network under ONNX Runtime: export, load, and run it in place of torch.

:func:`export_onnx` writes the segmentation network (fp32; batch, height and width axes
dynamic, so that one file serves full frames and the tracker's windows) to
``model.onnx`` with torch's TorchScript-based exporter (it needs only the ``onnx`` package,
not ``onnxscript``). :class:`OnnxNetwork` runs it with ONNX Runtime's CPU provider and
looks, to :meth:`vision.Detector.segment`, like the torch network: a callable from a
normalised ``(N, 3, H, W)`` tensor to logits. Everything around the network (resizing,
argmax, the ball probability, the geometry) is the same code for both backends, so their
masks differ only where the two runtimes' float rounding flips a near-tie
(``tests/vision/test_onnx.py`` bounds that).

An export is tied to its weights by a record beside it that :func:`verified_onnx` writes
after the export, ``model.onnx.json`` (:data:`RECORD_SUFFIX`): the SHA-256 of the
``.onnx`` file's bytes and of the ``model.safetensors`` it came from. A ``model.onnx`` is
used only when its bytes are the ones the record names and the record's weights are the
checkpoint's (the hash :func:`vision.checkpoint.load_model_state` checked as it loaded
them); any other file (another network's, one of older weights however new, one without a
record, one that does not load) is exported again, into the checkpoint folder or, when that
is read-only, into the user's cache under the weights' hash with its own record (so two
folders of the same weights share one file, and a folder's new weights never meet its old
export). The export also carries the hash in its own metadata (``metadata_props``, key
:data:`WEIGHTS_KEY`), for a reader of a stray file; that label is never trusted, since any
file can carry any label.

onnxruntime is an optional dependency (the ``dev`` extra installs it); without it, asking
for the backend is one clear error.
"""

from __future__ import annotations

import json
import logging
import os
import warnings
from pathlib import Path

import numpy as np
import torch

from armstrike import UserError, atomic_files, atomic_path, file_sha256, write_json

__all__ = ["ONNX_NAME", "RECORD_SUFFIX", "WEIGHTS_KEY", "OnnxNetwork", "export_onnx", "load_onnx",
           "verified_onnx"]

log = logging.getLogger(__name__)
ONNX_NAME = "model.onnx"
"""The exported network's file name inside a checkpoint folder."""
OPSET = 17
WEIGHTS_KEY = "armstrike.weights_sha256"
"""The ONNX metadata key holding the hex SHA-256 of the weights file an export came from
(a label the file carries about itself: never trusted, :func:`verified_onnx` reads the record)."""
RECORD_SUFFIX = ".json"
"""Appended to an export's file name, the record that ties it to its weights (``model.onnx.json``)."""
RECORD_FORMAT = "armstrike-onnx-export"
_ORT_MISSING = ("the onnxruntime backend needs onnxruntime: pip install onnxruntime "
                "(the dev extra has it), or use the torch backend")


def export_onnx(model: torch.nn.Module, input_size: tuple[int, int], path: Path,
                weights_sha256: str | None = None) -> Path:
    """Export ``model`` (eval mode, fp32) to ``path``, written atomically.

    The batch, height and width axes are dynamic (height and width must be multiples
    of 32, as for the torch network); ``input_size`` is only the example traced.

    Args:
        model: the segmentation network.
        input_size: ``(width, height)`` of its input, pixels.
        path: the ``.onnx`` file to write.
        weights_sha256: the hash of the weights file ``model`` was loaded from, recorded in
            the file's metadata (:data:`WEIGHTS_KEY`, a label only); None records none.

    Returns:
        ``path``.
    """
    w, h = input_size
    net = model.float().eval()
    device = next(net.parameters()).device
    dummy = torch.zeros(1, 3, h, w, device=device)
    with atomic_path(Path(path)) as tmp, warnings.catch_warnings(), torch.no_grad():
        warnings.simplefilter("ignore")
        torch.onnx.export(net, (dummy,), str(tmp), input_names=["image"], output_names=["logits"],
                          dynamic_axes={"image": {0: "batch", 2: "height", 3: "width"},
                                        "logits": {0: "batch", 2: "height", 3: "width"}},
                          opset_version=OPSET, dynamo=False)
        if weights_sha256 is not None:
            import onnx

            proto = onnx.load(str(tmp))
            entry = proto.metadata_props.add()
            entry.key, entry.value = WEIGHTS_KEY, weights_sha256
            onnx.save(proto, str(tmp))
    return Path(path)


def _ort():
    try:
        import onnxruntime
    except ImportError as exc:
        raise UserError(_ORT_MISSING) from exc
    return onnxruntime


class OnnxNetwork:
    """An exported network under ONNX Runtime (CPU), called like the torch network.

    Args:
        path: the ``.onnx`` file.
        threads: intra-op threads (None: ``torch.get_num_threads()``, so that the
            ``threads`` of :meth:`vision.Detector.load` applies to both backends).
    """

    def __init__(self, path: Path, threads: int | None = None) -> None:
        ort = _ort()
        options = ort.SessionOptions()
        options.intra_op_num_threads = int(threads or torch.get_num_threads())
        options.inter_op_num_threads = 1
        options.log_severity_level = 3
        try:
            self.session = ort.InferenceSession(str(path), options, providers=["CPUExecutionProvider"])
        except Exception as exc:  # noqa: BLE001 - onnxruntime raises its own exception types
            first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
            raise UserError(f"cannot load {path} with onnxruntime ({first}): delete it; the onnxruntime "
                            "backend (Detector.load(..., backend='onnxruntime'), python -m vision benchmark) "
                            "exports the network again") from exc
        self.path = Path(path)
        self.weights_sha256: str | None = self.session.get_modelmeta().custom_metadata_map.get(WEIGHTS_KEY)
        """The weights hash the file's metadata names (None: none): its label, not checked here;
        :func:`verified_onnx` is what ties a file to weights."""

    def __call__(self, x: torch.Tensor) -> torch.Tensor:
        """Logits ``(N, C, H, W)`` float32 of a normalised input ``(N, 3, H, W)``."""
        arr = np.ascontiguousarray(x.detach().float().cpu().numpy())
        return torch.from_numpy(self.session.run(None, {"image": arr})[0])


def _cache_dir() -> Path:
    return Path(os.environ.get("XDG_CACHE_HOME", Path.home() / ".cache")) / "armstrike" / "onnx"


def _record_path(path: Path) -> Path:
    return path.with_name(path.name + RECORD_SUFFIX)


def _tied(path: Path, digest: str) -> bool:
    """Whether ``path`` is an export of the weights of hash ``digest``: its record names them and
    the file's bytes are the ones the record names (a stale record of another file: no)."""
    record = _record_path(path)
    try:
        doc = json.loads(record.read_text())
    except (OSError, UnicodeDecodeError, ValueError):
        doc = None
    if not isinstance(doc, dict) or doc.get("format") != RECORD_FORMAT:
        log.info("%s has no export record (%s): exporting the network again", path, record.name)
        return False
    if doc.get("weights_sha256") != digest:
        log.warning("%s was exported from other weights (sha256 %s, the checkpoint's is %s): not using it",
                    path, str(doc.get("weights_sha256"))[:12], digest[:12])
        return False
    try:
        same = file_sha256(path) == doc.get("onnx_sha256")
    except OSError as exc:
        log.warning("%s cannot be read (%s): exporting the network again", path, exc.strerror)
        return False
    if not same:
        log.warning("%s is not the file its record %s names (SHA-256 differs): not using it", path, record.name)
    return same


def _export_tied(model: torch.nn.Module, input_size: tuple[int, int], path: Path, digest: str) -> Path:
    """Export ``model`` to ``path`` with its record (the file's hash and the weights'), as a unit:
    the record is renamed into place after the file, so that it names the file beside it."""
    record = _record_path(path)
    try:
        with atomic_files(path, record) as tmp:
            export_onnx(model, input_size, tmp / path.name, digest)
            write_json(tmp / record.name, {"format": RECORD_FORMAT, "onnx": path.name,
                                           "onnx_sha256": file_sha256(tmp / path.name), "weights_sha256": digest,
                                           "opset": OPSET}, indent=1)
    except OSError as exc:
        raise UserError(f"cannot write {path} ({exc.strerror}): make {path.parent} writable, "
                        "or set XDG_CACHE_HOME") from exc
    return path


def verified_onnx(folder: Path, model: torch.nn.Module, input_size: tuple[int, int], weights_sha256: str) -> Path:
    """The path of an ONNX export of exactly the checkpoint's weights.

    Tries the folder's ``model.onnx``, then the user cache's copy for the weights' hash
    (``$XDG_CACHE_HOME/armstrike/onnx/<sha256>.onnx``); returns the first whose record
    (``model.onnx.json``) names the weights and the file's own bytes. Otherwise (none,
    another network's, one without a record, one that does not load) exports ``model`` and
    records it: into the folder, or into the cache when the folder is read-only. ONNX Runtime
    and OpenVINO both read the file it names.

    Args:
        folder: the checkpoint folder (``model.safetensors``).
        model: the network loaded from it (CPU), exported if need be.
        input_size: ``(width, height)`` of its input, pixels.
        weights_sha256: the hash of the weights ``model`` was loaded from (what
            :func:`vision.checkpoint.load_model_state` returns).

    Raises:
        UserError: onnx is missing, or no export can be written.
    """
    cached = _cache_dir() / f"{weights_sha256[:32]}.onnx"
    for path in (folder / ONNX_NAME, cached):
        if path.is_file() and _tied(path, weights_sha256):
            return path
    path = folder / ONNX_NAME
    if not os.access(folder, os.W_OK):
        path = cached
        log.warning("%s is read-only: exporting the network to %s", folder, path)
        try:
            path.parent.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise UserError(f"{folder} is read-only and the cache {path.parent} cannot be created "
                            f"({exc.strerror}): make one writable, or set XDG_CACHE_HOME") from exc
    log.info("exporting the network to %s", path)
    return _export_tied(model, input_size, path, weights_sha256)


def load_onnx(folder: Path, model: torch.nn.Module, input_size: tuple[int, int], weights_sha256: str,
              threads: int | None = None) -> OnnxNetwork:
    """The checkpoint's network under ONNX Runtime, from :func:`verified_onnx`'s export.

    Args:
        folder: the checkpoint folder (``model.safetensors``).
        model: the network loaded from it (CPU), exported if need be.
        input_size: ``(width, height)`` of its input, pixels.
        weights_sha256: as :func:`verified_onnx`'s.
        threads: as :class:`OnnxNetwork`'s.

    Raises:
        UserError: onnxruntime is missing, or no export can be written.
    """
    _ort()
    path = verified_onnx(folder, model, input_size, weights_sha256)
    try:
        return OnnxNetwork(path, threads)
    except UserError as exc:  # a file onnx reads that onnxruntime does not: export it again
        log.warning("%s does not load (%s); exporting the network again", path, exc)
        return OnnxNetwork(_export_tied(model, input_size, path, weights_sha256), threads)
