"""The int8 record of a checkpoint: ``CKPT/int8/int8.json``, the gate's verdicts and the files
they are of.

``python -m vision quantize`` writes the int8 folder as a unit
(:func:`vision.openvino_backend.save_int8`): OpenVINO's network (``model.xml``, ``model.bin``),
ONNX Runtime's (``model_qdq.onnx``) and this record. The record names the weights' hash each
network was quantised from, each gate verdict (OpenVINO's at its top level, ONNX Runtime's in
its ``onnxruntime-int8`` entry) and the SHA-256 of each of the folder's files (``files``).

An int8 network is used only when its files are the ones the record names
(:func:`int8_files_refusal`): a label alone can be carried by any file, the record ties it. A
record written before records named the files ties nothing and is refused (quantise again).
:func:`int8_admitted` is what :func:`vision.runtime.candidates` asks of each int8 runtime;
the loaders (:func:`vision.openvino_backend.load_openvino`, :func:`vision.onnx_int8.load_onnx_int8`)
check the files again and the weights' hash the network carries.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

from armstrike import file_sha256, read_json

__all__ = ["INT8_DIR", "INT8_RECORD", "OPENVINO_FILES", "OPENVINO_XML", "int8_admitted", "int8_entry",
           "int8_files_refusal", "read_int8_record"]

INT8_DIR = "int8"
"""The int8 networks' folder inside a checkpoint folder (their files and ``int8.json``)."""
INT8_RECORD = "int8.json"
"""The int8 folder's gate record (:func:`read_int8_record`)."""
OPENVINO_XML = "model.xml"
OPENVINO_FILES = (OPENVINO_XML, "model.bin")
"""The OpenVINO int8 network's files in the int8 folder."""


def read_int8_record(folder: Path) -> dict[str, Any] | None:
    """The checkpoint folder's int8 gate record (``int8/int8.json``), or None where there is none."""
    path = Path(folder) / INT8_DIR / INT8_RECORD
    if not path.is_file():
        return None
    return read_json(path, invalid_hint="run python -m vision quantize again")


def int8_entry(record: dict[str, Any], name: str) -> dict[str, Any] | None:
    """The gate verdict of the int8 runtime ``name`` in an int8 record: OpenVINO's is the
    record's top level (None where this quantisation skipped it), ONNX Runtime's its
    ``onnxruntime-int8`` entry (None in a record written before there was one)."""
    if name == "openvino-int8":
        return record if record.get("int8") is not None else None
    entry = record.get(name)
    return entry if isinstance(entry, dict) else None


def int8_files_refusal(folder: Path, names: Sequence[str], record: dict[str, Any] | None = None) -> str | None:
    """Why the files ``names`` of checkpoint ``folder``'s int8 folder are not the ones its record
    names by their SHA-256 (``files``), or None where they are. A record that names no files
    (written before records did) ties nothing but a label to the weights: refused too.

    Args:
        folder: the checkpoint folder.
        names: one int8 network's files (:data:`OPENVINO_FILES`, ONNX Runtime's ``model_qdq.onnx``).
        record: the folder's record, read already; None: read it.
    """
    record = read_int8_record(folder) if record is None else record
    files = record.get("files") if isinstance(record, dict) else None
    if files is None:
        return f"{Path(folder) / INT8_DIR / INT8_RECORD} names no files' hashes (written before int8 records did)"
    for name in names:
        path = Path(folder) / INT8_DIR / name
        try:
            same = isinstance(files, dict) and file_sha256(path) == files.get(name)
        except OSError as exc:
            return f"{path} cannot be read ({exc.strerror})"
        if not same:
            return f"{path} is not the file {INT8_RECORD} names (SHA-256 differs)"
    return None


def int8_admitted(folder: Path, name: str, weights_sha256: str) -> tuple[bool, str]:
    """Whether the folder's int8 network of runtime ``name`` exists, is of the weights of hash
    ``weights_sha256`` (its files the ones its record names) and passed the gate; and why."""
    record = read_int8_record(folder)
    if record is None:
        return False, "no int8 network (python -m vision quantize)"
    entry = int8_entry(record, name)
    if entry is None:
        return False, "no int8 network of this runtime in its int8 record (python -m vision quantize)"
    if entry.get("file") and not (Path(folder) / INT8_DIR / str(entry["file"])).is_file():
        return False, f"its int8 record names {INT8_DIR}/{entry['file']}, which is not there (quantise again)"
    if entry.get("weights_sha256") != weights_sha256:
        return False, "its int8 network is of other weights (quantise again)"
    refusal = int8_files_refusal(folder, OPENVINO_FILES if name == "openvino-int8" else (str(entry.get("file")),),
                                 record)
    if refusal is not None:
        return False, f"{refusal} (quantise again)"
    if not entry.get("admitted"):
        return False, "its int8 network failed the accuracy gate"
    return True, "int8 within the gate"
