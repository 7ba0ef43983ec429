"""``python -m vision quantize``: int8 networks for a checkpoint, and their accuracy gate.

NNCF's post-training quantisation (:func:`vision.openvino_backend.quantize_int8`, for
OpenVINO) and ONNX Runtime's static QDQ quantisation (:func:`vision.onnx_int8.quantize_qdq`)
take the activations' ranges from the same inputs, frames of the level the detector serves;
then fp32 (torch) and each int8 network run over the detector benchmark's held-out frames
through the same geometry (:func:`vision.benchmark.accuracy_records`), and
:func:`vision.runtime.gate` decides whether its ball and bucket errors stay within 0.1 mm
(median) and 0.3 mm (p95) of fp32's. The networks and the verdicts go to ``CKPT/int8/``, as
a unit, either way; ``backend="auto"`` considers an int8 runtime only where its verdict
admits it (:func:`vision.runtime.candidates`). ``--runtimes`` makes one of the two alone
(one that fails to quantise is one error line saying so).

:func:`compare_runtimes` is the same comparison for any runtimes (``vision benchmark
--runtimes``), with each one's milliseconds a call on the same CPU, timed in turns.
"""

from __future__ import annotations

import logging
import os
import shutil
import tempfile
from collections.abc import Callable
from functools import partial
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path
from typing import Any

import numpy as np
import torch

from armstrike import UserError, commit, cpu_model, progress
from vision.autotune import time_in_turns
from vision.benchmark import accuracy_records, summarise
from vision.checkpoint import resolve_checkpoint
from vision.config import QuantizeArgs
from vision.data import read_dataset, read_frame
from vision.detector import Detector
from vision.int8_record import INT8_DIR
from vision.model import to_input
from vision.onnx_backend import verified_onnx
from vision.onnx_int8 import ORT_INT8, ORT_INT8_NAME, QUANTISER, OnnxInt8Network, quantize_qdq
from vision.openvino_backend import OpenVinoNetwork, quantize_int8, save_int8
from vision.runtime import GATE_MEDIAN_MM, GATE_P95_MM, INT8_RUNTIMES, gate

__all__ = ["calibration_inputs", "compare_runtimes", "quantize", "runtime_errors"]

log = logging.getLogger(__name__)


def calibration_inputs(index: Any, n: int, crop: int, mean: tuple[float, ...], std: tuple[float, ...],
                       seed: int = 0) -> list[np.ndarray]:
    """Normalised ``(1, 3, h, w)`` float32 inputs from the first ``n`` frames: whole frames up to
    ``crop`` px, else ``crop`` px squares at native scale, the even frames' around the ball's
    true pixel centre (where it is in view) and the odd frames' anywhere."""
    rng = np.random.default_rng(np.random.SeedSequence(seed))
    out = []
    for i in progress(range(min(n, len(index))), desc="calibration frames"):
        rgb = read_frame(index, i)[0]
        h, w = rgb.shape[:2]
        if max(h, w) > crop:
            uv = np.asarray(index.frames[i].get("ball_uv_px", (np.nan, np.nan)), float)
            if i % 2 == 0 and np.all(np.isfinite(uv)):
                u0, v0 = int(round(uv[0])) - crop // 2, int(round(uv[1])) - crop // 2
            else:
                u0, v0 = int(rng.integers(0, w - crop + 1)), int(rng.integers(0, h - crop + 1))
            u0, v0 = min(max(u0, 0), w - crop), min(max(v0, 0), h - crop)
            rgb = rgb[v0:v0 + crop, u0:u0 + crop]
        x = to_input(torch.from_numpy(np.ascontiguousarray(rgb))[None], mean, std)
        out.append(np.ascontiguousarray(x.numpy()))
    return out


def runtime_errors(records: list[dict[str, Any]], visible_fraction: float = 0.5) -> dict[str, dict[str, float]]:
    """The ball's and the bucket's world errors, mm, of one runtime's benchmark records
    (:func:`vision.benchmark.accuracy_records`): the returned estimates, ``unet_refined``
    for the ball on the table at least half visible, ``unet_fit`` for the bucket."""
    summary = summarise(records, visible_fraction)
    return {"ball_mm": summary["ball_error_on_table"]["unet_refined"]["mm"],
            "bucket_mm": summary["bucket_error"]["unet_fit"]["mm"],
            "ball_found_rate": {"value": summary["ball_detection"]["found_rate"]}}


def _errors(detector: Detector, index: Any, n: int, batch_size: int) -> dict[str, Any]:
    records, _ = accuracy_records(detector, index, n, batch_size)
    return runtime_errors(records)


def _line(name: str, errs: dict[str, Any], excess: dict[str, float] | None = None, ok: bool | None = None) -> str:
    b, k = errs["ball_mm"], errs["bucket_mm"]
    text = (f"  {name:16s} ball {b['median']:.3f} / {b['p95']:.3f} mm, bucket {k['median']:.3f} / "
            f"{k['p95']:.3f} mm (median / p95)")
    if excess is not None:
        text += (f"; minus fp32: ball {excess['ball_median']:+.3f} / {excess['ball_p95']:+.3f}, bucket "
                 f"{excess['bucket_median']:+.3f} / {excess['bucket_p95']:+.3f} mm: "
                 + ("within the gate" if ok else "OUTSIDE the gate"))
    return text


def compare_runtimes(checkpoint: Any, data: Any, runtimes: tuple[str, ...], max_frames: int | None = None,
                     batch_size: int = 16, threads: int | None = None, time_batch: int = 8,
                     budget_s: float = 0.5) -> dict[str, Any]:
    """Each runtime's ball and bucket errors on the held-out frames beside torch's fp32, and
    whether each stays within the int8 gate; with ``time_batch``, also each one's median
    milliseconds a call on the first ``time_batch`` held-out frames, timed in turns
    (:func:`vision.autotune.time_in_turns`, ``budget_s`` each) on ``threads``. Printed, and
    returned as a dict."""
    index = read_dataset(data)
    n = len(index) if max_frames is None else min(max_frames, len(index))
    ref = Detector.load(checkpoint, device="cpu", bf16=False, threads=threads)
    fp32 = _errors(ref, index, n, batch_size)
    doc: dict[str, Any] = {"checkpoint": str(checkpoint), "data": str(data), "frames": n, "cpu_model": cpu_model(), "commit": commit(),
                           "gate_mm": {"median": GATE_MEDIAN_MM, "p95": GATE_P95_MM},
                           "torch_fp32": fp32, "runtimes": {}}
    print(f"the ball's and the bucket's world errors on {n} held-out frames, by runtime:")
    print(_line("torch fp32", fp32))
    dets = {"torch fp32": ref}
    for name in runtimes:
        det = Detector.load(checkpoint, device="cpu", backend=name, threads=threads)
        errs = _errors(det, index, n, batch_size)
        ok, excess = gate(fp32, errs)
        label = f"{name} ({'bf16' if det.bf16 else 'fp32'})" if name == "torch" else name
        doc["runtimes"][name] = {"errors": errs, "excess_mm": excess, "within_gate": ok, "bf16": det.bf16}
        dets[name] = det
        print(_line(label, errs, excess, ok))
    if time_batch:
        doc["timing"] = _time(dets, index, min(time_batch, len(index)), budget_s)
        print(doc["timing"]["line"])
    return doc


def _time(dets: dict[str, Detector], index: Any, batch: int, budget_s: float) -> dict[str, Any]:
    """Each detector's median ms a :meth:`Detector.segment` call on ``batch`` held-out frames, in turns."""
    rgbs = np.stack([read_frame(index, i)[0] for i in range(batch)])
    ms = time_in_turns({name: partial(det.segment, rgbs) for name, det in dets.items()}, budget_s)
    threads = torch.get_num_threads()
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    timed = ", ".join(f"{name} {v:.1f}" for name, v in sorted(ms.items(), key=lambda kv: kv[1]))
    line = (f"ms a call ({batch} frames of {rgbs.shape[2]}x{rgbs.shape[1]} px, {threads} thread"
            f"{'s' if threads > 1 else ''} on {cpu_model()}, load {load:.1f} on {os.cpu_count()} cores, timed in "
            f"turns): {timed}")
    return {"ms_per_call": ms, "batch": batch, "threads": threads, "load_average": load, "cores": os.cpu_count(),
            "line": line}


def _quantised(name: str, make: Callable[[], Any]) -> Any:
    """``make()``, or one :class:`UserError` line naming the runtime whose quantisation failed
    and how to make the other int8 network alone."""
    others = " ".join(r for r in INT8_RUNTIMES if r != name)
    try:
        return make()
    except UserError as exc:
        raise UserError(f"{name}: {exc}; or give --runtimes {others} to make the other int8 network alone") from exc
    except Exception as exc:  # noqa: BLE001 - NNCF, OpenVINO and ONNX Runtime raise their own types
        first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise UserError(f"{name}: the network could not be quantised ({type(exc).__name__}: {first}): give "
                        f"--runtimes {others} to make the other int8 network alone") from exc


def quantize(args: QuantizeArgs) -> dict[str, Any]:
    """Quantise (each of ``args.runtimes``), compare on the held-out frames, write ``CKPT/int8/``
    as a unit; returns the gate record (OpenVINO's verdict at its top level, ONNX Runtime's in
    its ``onnxruntime-int8`` entry)."""
    if args.threads:
        torch.set_num_threads(args.threads)
    folder = resolve_checkpoint(args.checkpoint)
    ref = Detector.load(folder, device="cpu", bf16=False)
    calib, test = read_dataset(args.calibration_data), read_dataset(args.data)
    fw, fh = ref.frame_size
    for what, index in (("--calibration-data", calib), ("--data", test)):
        if (index.resolution, index.resolution) != (fw, fh):
            raise UserError(f"{what} {index.root}: {index.resolution} px frames, but the checkpoint sees "
                            f"{fw}x{fh} px frames: give a dataset of that resolution")
    digest = ref.weights_sha256  # of the weights it loaded, checked against detector.json's
    inputs = calibration_inputs(calib, args.calibration_frames, args.crop, ref._mean, ref._std, args.seed)
    model = ref.model.cpu()
    work = Path(tempfile.mkdtemp(dir=folder, prefix=f".{INT8_DIR}.work."))  # ONNX Runtime's file until saved
    try:
        quantised, nets = None, {}
        if "openvino-int8" in args.runtimes:
            quantised = _quantised("openvino-int8", lambda: quantize_int8(
                folder, model, ref.input_size, inputs, digest))  # type: ignore[arg-type]
            nets["openvino-int8"] = OpenVinoNetwork(quantised, args.threads)
        if ORT_INT8 in args.runtimes:
            qdq = work / ORT_INT8_NAME
            nets[ORT_INT8] = _quantised(ORT_INT8, lambda: OnnxInt8Network(quantize_qdq(
                verified_onnx(folder, model, ref.input_size, digest), inputs, qdq, digest), args.threads))  # type: ignore[arg-type]
        n = len(test) if args.max_frames is None else min(args.max_frames, len(test))
        fp32_errors = _errors(ref, test, n, args.batch_size)
        verdicts = {}
        for name, net in nets.items():
            errs = _errors(Detector(ref.model, ref.config, torch.device("cpu"), False, True, net, name), test, n,
                           args.batch_size)
            verdicts[name] = (errs, *gate(fp32_errors, errs))
        ov = verdicts.get("openvino-int8")
        record: dict[str, Any] = {
            "weights_sha256": digest, "admitted": bool(ov and ov[1]),
            "gate_mm": {"median": GATE_MEDIAN_MM, "p95": GATE_P95_MM},
            "calibration": {"data": str(args.calibration_data), "manifest_sha256": calib.manifest_sha256,
                            "frames": len(inputs), "crop_px": args.crop if max(fw, fh) > args.crop else None,
                            "seed": args.seed},
            "held_out": {"data": str(args.data), "manifest_sha256": test.manifest_sha256, "frames": n},
            "fp32": fp32_errors, "int8": ov[0] if ov else None, "excess_mm": ov[2] if ov else None,
            "cpu_model": cpu_model(), "commit": commit()}
        if ORT_INT8 in verdicts:
            errs, ok, excess = verdicts[ORT_INT8]
            record[ORT_INT8] = {"file": ORT_INT8_NAME, "weights_sha256": digest, "admitted": ok, "int8": errs,
                                "excess_mm": excess, "quantiser": {**QUANTISER, "onnxruntime": _version("onnxruntime")}}
        path = save_int8(folder, quantised, record, {ORT_INT8_NAME: work / ORT_INT8_NAME} if ORT_INT8 in nets else None)
    finally:
        shutil.rmtree(work, ignore_errors=True)
    print(f"the ball's and the bucket's world errors on {n} held-out frames:")
    print(_line("torch fp32", fp32_errors))
    for name, (errs, ok, excess) in verdicts.items():
        print(_line(name, errs, excess, ok))
    said = "; ".join(f"{name} {'admitted' if ok else 'NOT admitted'}" for name, (_, ok, _) in verdicts.items())
    print(f"wrote {path}/ ({said}: backend auto considers an int8 runtime for {folder} only where admitted)")
    return record


def _version(package: str) -> str:
    try:
        return version(package)
    except PackageNotFoundError:
        return "-"
