"""What ``rl train --resume`` reads of a run that stopped, and what it cuts back.

- :func:`latest_checkpoint`: the newest complete checkpoint, the one a resume goes on from;
- :func:`cut_events`: the TensorBoard events logged after it (the dead branch), dropped from the
  run's events files before the resumed run logs its own (``episodes.csv`` and
  ``evaluations.npz`` are cut by their callbacks, :mod:`rl.training.callbacks`);
- :func:`go_on`: what a run stopped by a full disk says to do next.

The events files are cut on disk, not marked for TensorBoard to purge (``SummaryWriter``'s
``purge_step``): a mark holds only for readers that honour it, and SB3 builds its writer without
one; a cut file reads the same in every reader.
"""

from __future__ import annotations

import logging
import struct
from pathlib import Path

from armstrike import UserError, atomic_write
from rl.policies.saved import policy_files

__all__ = ["cut_events", "go_on", "latest_checkpoint"]

log = logging.getLogger(__name__)
_HEADER = struct.Struct("<QI")
"""A TFRecord's head: the data's length (uint64) and its masked CRC-32C (uint32); then the data
and its own masked CRC-32C (uint32)."""


def _checkpoints(run: Path, algo: str) -> list[Path]:
    """The run's checkpoint zips there are, newest first (by time; of a tie, the later step)."""
    ckpts = sorted((run / "checkpoints").glob(f"{algo}_*_steps.zip"), key=lambda p: int(p.stem.split("_")[1]))
    ckpts = [p for p in [*ckpts, run / "model.zip"] if p.is_file()]
    return sorted(reversed(ckpts), key=lambda p: p.stat().st_mtime, reverse=True)


def latest_checkpoint(run: Path, algo: str) -> Path:
    """The newest complete checkpoint of ``run`` (``checkpoints/ALGO_N_steps.zip`` or ``model.zip``
    with its ``.json`` and ``.safetensors``); each newer one that is not gets a warning line.

    Raises:
        UserError: the run has no complete checkpoint.
    """
    for path in _checkpoints(run, algo):
        missing = [f.name for f in policy_files(path) if not f.is_file()]
        if not missing:
            return path
        log.warning("skipping the incomplete checkpoint %s (no %s): resuming from an older one", path,
                    " or ".join(missing))
    raise UserError(f"{run} has no complete checkpoint to resume from (checkpoints/{algo}_*_steps.zip or model.zip, "
                    "with its .json and .safetensors): start a new run")


def go_on(run: Path, algo: str) -> str:
    """What a run stopped by a full disk keeps and says to do once space is freed: resume from its
    checkpoints, or, with none yet, start again."""
    if any(all(f.is_file() for f in policy_files(p)) for p in _checkpoints(run, algo)):
        return f"its checkpoints are whole; free some space, then go on with `python -m rl train --resume {run}`"
    return "it had written no checkpoint yet; free some space, then start it again (with --overwrite)"


def _records(data: bytes) -> tuple[list[tuple[int | None, bytes]], bool]:
    """The TFRecords of an events file's bytes, each as (its event's step, or None where it does
    not parse; its bytes), and whether the file ends in a record a kill left unfinished."""
    from tensorboard.compat.proto.event_pb2 import Event

    records, pos = [], 0
    while pos + _HEADER.size <= len(data):
        length = _HEADER.unpack_from(data, pos)[0]
        start, end = pos + _HEADER.size, pos + _HEADER.size + length + 4
        if end > len(data):
            break
        try:
            step: int | None = Event.FromString(data[start:end - 4]).step
        except Exception:  # protobuf's DecodeError: a record that is no event, kept as it is
            step = None
        records.append((step, data[pos:end]))
        pos = end
    return records, pos < len(data)


def cut_events(folder: Path, steps: int) -> list[Path]:
    """Cut every TensorBoard events file under ``folder`` back to env step ``steps``: the events
    logged at a later step, and a last record that a kill left unfinished, go; the rest stay byte
    for byte (a file with nothing to cut is not touched). Call it before the resumed run's writer
    opens its own file.

    Returns:
        The files cut.
    """
    cut = []
    for path in sorted(folder.rglob("events.out.tfevents.*")):
        records, unfinished = _records(path.read_bytes())
        kept = [record for step, record in records if step is None or step <= steps]
        if unfinished or len(kept) < len(records):
            atomic_write(path, b"".join(kept))
            cut.append(path)
    if cut:
        log.info("cut %d TensorBoard events files of %s back to step %d", len(cut), folder, steps)
    return cut
