"""``python -m vision pareto``: each detector's world error against its cost in the loop, for
every runtime that can run it here, and the Pareto front of the two.

A checkpoint is measured on the held-out dataset of its own frame size: its ball and bucket
world errors (:func:`vision.quantize.compare_runtimes`, the detector benchmark's estimates)
and the milliseconds per input of each runtime on one thread, timed in turns
(:func:`vision.autotune.time_in_turns`) on the input the loop gives it: the full frame for a
network of the acquisition frame's size (detector mode's every step), windows of
``--window-px`` for a larger one (the sensor's native reads and tracker windows). A row is on
the front where no row of the same input is both cheaper and more accurate (ball p95). The
table goes to ``OUT/pareto.md`` and ``OUT/pareto.json`` (with the CPU model, commit, command
and wall time) and, with ``--doc``, between the markers of a markdown page.
"""

from __future__ import annotations

import shlex
import sys
import time
from functools import partial
from pathlib import Path
from typing import Any

import numpy as np
import torch

from armstrike import UserError, atomic_write, commit, cpu_model, write_json
from vision.autotune import time_in_turns
from vision.checkpoint import Checkpoint
from vision.config import ParetoArgs
from vision.data import read_dataset
from vision.detector import Detector
from vision.quantize import compare_runtimes
from vision.runtime import candidates

__all__ = ["DOC_BEGIN", "DOC_END", "front", "pareto", "table", "write_into_doc"]

DOC_BEGIN = "<!-- pareto:begin (written by python -m vision pareto) -->"
"""The marker after which ``--doc`` writes the table."""
DOC_END = "<!-- pareto:end -->"
"""The marker before which the table ends."""
FRAME_PX = 128
"""The acquisition frame's side: a network of this size (or less) is timed on full frames."""


def front(rows: list[dict[str, Any]]) -> list[bool]:
    """Whether each row is on the Pareto front of its input: no row of the same ``input`` is at
    most as costly and at most as wrong (``ms``, ``ball_p95_mm`` to 0.01 mm, the table's
    precision: runtimes of one network that read alike differ by float noise), and better in one."""
    err = [round(float(r["ball_p95_mm"]), 2) for r in rows]
    out = []
    for k, r in enumerate(rows):
        dominated = any(j != k and o["input"] == r["input"] and o["ms"] <= r["ms"] and err[j] <= err[k]
                        and (o["ms"] < r["ms"] or err[j] < err[k]) for j, o in enumerate(rows))
        out.append(not dominated and bool(np.isfinite(r["ball_p95_mm"])))
    return out


def _dataset_for(frame_px: int, data: tuple[Path, ...], checkpoint: Path) -> Path:
    for d in data:
        if read_dataset(d).resolution == frame_px:
            return d
    raise UserError(f"{checkpoint}: no --data of its {frame_px} px frames: add its held-out dataset")


def _network(cfg: dict[str, Any]) -> str:
    decoder = cfg.get("decoder_channels")
    name = f"{cfg.get('encoder', 'resnet18')} depth {cfg.get('encoder_depth', 5)}"
    return name + (f", decoder {'/'.join(str(c) for c in decoder)}" if decoder else "")


def _plan(checkpoint: Path, args: ParetoArgs) -> tuple[Checkpoint, Path]:
    """``checkpoint`` opened, and the held-out dataset of its frame size."""
    opened = Checkpoint.open(checkpoint)
    return opened, _dataset_for(int(opened.config["camera"]["width"]), args.data, checkpoint)


def _measure(checkpoint: Path, opened: Checkpoint, data: Path, args: ParetoArgs) -> list[dict[str, Any]]:
    """One row per runtime that can run ``checkpoint`` (``opened``) here."""
    cfg = opened.config
    px = int(cfg["camera"]["width"])
    names, _ = candidates(opened.folder, opened.weights_sha256)
    accuracy = compare_runtimes(opened.folder, data, tuple(names), args.max_frames, threads=1, time_batch=0)  # timed below
    windows = px > FRAME_PX
    side = args.window_px if windows else px
    rgbs = np.random.default_rng(0).integers(0, 256, (args.batch, side, side, 3), dtype=np.uint8)
    saved = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        runs = {}
        for name in names:
            det = Detector.load(opened, device="cpu", backend=name, tracker_noise=False, threads=1)
            runs[name] = partial(det.segment_windows if windows else det.segment, rgbs)
        ms = time_in_turns(runs, args.budget_s)
    finally:
        torch.set_num_threads(saved)
    rows = []
    for name in names:
        run = accuracy["runtimes"][name]
        errs = run["errors"]
        label = name + (" (bf16)" if name == "torch" and run["bf16"] else " (fp32)" if name == "torch" else "")
        rows.append({"checkpoint": str(checkpoint), "network": _network(cfg), "frame_px": px,
                     "input": f"{side} px {'windows' if windows else 'frames'}", "runtime": label,
                     "ms": ms[name] / args.batch, "ball_median_mm": errs["ball_mm"]["median"],
                     "ball_p95_mm": errs["ball_mm"]["p95"], "bucket_median_mm": errs["bucket_mm"]["median"],
                     "bucket_p95_mm": errs["bucket_mm"]["p95"], "within_gate": run["within_gate"],
                     "held_out": str(data), "frames": accuracy["frames"]})
    return rows


def table(rows: list[dict[str, Any]], provenance: dict[str, Any]) -> str:
    """The markdown table of ``rows`` (with ``on_front``), by input then cost, and its caption."""
    lines = ["| input | network | checkpoint | runtime | ms an input, one thread | ball median / p95 | "
             "bucket median / p95 | on the front |", "| --- | --- | --- | --- | --- | --- | --- | --- |"]
    for r in sorted(rows, key=lambda r: (r["input"], r["ms"])):
        lines.append(f"| {r['input']} | {r['network']} | `{r['checkpoint']}` | {r['runtime']} | {r['ms']:.2f} | "
                     f"{r['ball_median_mm']:.2f} / {r['ball_p95_mm']:.2f} mm | "
                     f"{r['bucket_median_mm']:.2f} / {r['bucket_p95_mm']:.2f} mm | {'yes' if r['on_front'] else ''} |")
    caption = (f"On {provenance['cpu_model']}, one thread, batches of {provenance['batch']}; errors on the first "
               f"{provenance['max_frames'] or 'all'} held-out frames of each network's size; written by "
               f"`{provenance['command']}` in {provenance['wall_s']:.0f} s. A row is on the front where no row of "
               "its input is both cheaper and more accurate (ball p95); int8 rows are those within the gate.")
    return "\n".join(lines) + "\n\n" + caption + "\n"


def write_into_doc(doc: Path, text: str) -> None:
    """Replace what stands between ``doc``'s pareto markers with ``text`` (atomically)."""
    page = doc.read_text()
    head, rest = page.split(DOC_BEGIN, 1)
    _, tail = rest.split(DOC_END, 1)
    atomic_write(doc, head + DOC_BEGIN + "\n" + text + DOC_END + tail)


def pareto(args: ParetoArgs) -> dict[str, Any]:
    """Measure every checkpoint in every runtime that can run it; write the table and return it."""
    if args.doc is not None:  # before the work
        text = args.doc.read_text() if args.doc.is_file() else ""
        if DOC_BEGIN not in text or DOC_END not in text:
            raise UserError(f"--doc {args.doc}: no pareto markers: put the lines {DOC_BEGIN!r} and {DOC_END!r} "
                            "where the table goes")
    t0 = time.perf_counter()
    plans = [(ckpt, *_plan(ckpt, args)) for ckpt in args.checkpoints]
    args.out.mkdir(parents=True, exist_ok=True)  # before the work: a folder that cannot be made fails now
    rows = [row for plan in plans for row in _measure(*plan, args)]
    for row, on in zip(rows, front(rows), strict=True):
        row["on_front"] = on
    provenance = {"cpu_model": cpu_model(), "commit": commit(), "batch": args.batch, "max_frames": args.max_frames,
                  "command": "python -m vision " + shlex.join(sys.argv[1:]) if sys.argv[1:2] == ["pareto"]
                  else "python -m vision pareto", "wall_s": time.perf_counter() - t0}
    text = table(rows, provenance)
    atomic_write(args.out / "pareto.md", text)
    doc = {"provenance": provenance, "rows": rows}
    write_json(args.out / "pareto.json", doc, indent=1)
    if args.doc is not None:
        write_into_doc(args.doc, text)
    print(text)
    return doc
