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

onnxruntime is an optional dependency (the ``dev`` extra installs it); without it, asking
for the backend is one clear error.
"""

from __future__ import annotations

import hashlib
import logging
import os
import warnings
from pathlib import Path

import numpy as np
import torch

from armstrike import UserError, atomic_path

__all__ = ["BACKENDS", "ONNX_NAME", "OnnxNetwork", "export_onnx", "onnx_path_for"]

log = logging.getLogger(__name__)
ONNX_NAME = "model.onnx"
"""The exported network's file name inside a checkpoint folder."""
BACKENDS = ("torch", "onnxruntime")
"""The Detector's network backends."""
OPSET = 17


def export_onnx(model: torch.nn.Module, input_size: tuple[int, int], path: Path) -> Path:
    """Export ``model`` (eval mode, fp32) to ``path``, written atomically.

    The batch, height and width axes are dynamic (height and width must be multiples
    of 32, as for the torch network); ``input_size`` is only the example traced.

    Args:
        model: the segmentation network.
        input_size: ``(width, height)`` of its input, pixels.
        path: the ``.onnx`` file to write.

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
    return Path(path)


class OnnxNetwork:
    """An exported network under ONNX Runtime (CPU), called like the torch network.

    Args:
        path: the ``.onnx`` file.
        threads: intra-op threads (None: ``torch.get_num_threads()``, so that the
            ``threads`` of :meth:`vision.Detector.load` applies to both backends).
    """

    def __init__(self, path: Path, threads: int | None = None) -> None:
        try:
            import onnxruntime as ort
        except ImportError as exc:
            raise UserError("the onnxruntime backend needs onnxruntime: pip install onnxruntime "
                            "(the dev extra has it), or use the torch backend") from exc
        options = ort.SessionOptions()
        options.intra_op_num_threads = int(threads or torch.get_num_threads())
        options.inter_op_num_threads = 1
        options.log_severity_level = 3
        try:
            self.session = ort.InferenceSession(str(path), options, providers=["CPUExecutionProvider"])
        except Exception as exc:  # noqa: BLE001 - onnxruntime raises its own exception types
            raise UserError(f"cannot load {path} with onnxruntime ({exc}): export it again with "
                            "python -m vision export-onnx") from exc
        self.path = Path(path)

    def __call__(self, x: torch.Tensor) -> torch.Tensor:
        """Logits ``(N, C, H, W)`` float32 of a normalised input ``(N, 3, H, W)``."""
        arr = np.ascontiguousarray(x.detach().float().cpu().numpy())
        return torch.from_numpy(self.session.run(None, {"image": arr})[0])


def onnx_path_for(folder: Path, model: torch.nn.Module, input_size: tuple[int, int]) -> Path:
    """The checkpoint's exported network: its folder's ``model.onnx``, or for a read-only folder
    a copy under the user's cache; exported first when missing or older than the weights."""
    weights = folder / "model.safetensors"
    cache = (Path(os.environ.get("XDG_CACHE_HOME", Path.home() / ".cache")) / "armstrike" / "onnx"
             / f"{hashlib.sha1(str(folder.resolve()).encode()).hexdigest()[:16]}.onnx")
    for path in (folder / ONNX_NAME, cache):
        if path.is_file() and (not weights.is_file() or path.stat().st_mtime >= weights.stat().st_mtime):
            return path
    path = folder / ONNX_NAME
    if not os.access(folder, os.W_OK):
        cache.parent.mkdir(parents=True, exist_ok=True)
        path = cache
        log.warning("%s is read-only: exporting the network to %s", folder, path)
    log.info("exporting the network to %s", path)
    return export_onnx(model, input_size, path)
