"""TensorBoard events files cut back to a checkpoint's step: :func:`cut_events`.

A resumed run (``rl train --resume``, ``vision train --resume``) goes on from its checkpoint, so
whatever its killed process logged after that checkpoint is a dead branch. The events are cut on
disk, not marked for TensorBoard to purge (``SummaryWriter``'s ``purge_step``): a mark holds only
for readers that honour it, and SB3 builds its writer without one; a cut file reads the same in
every reader. tensorboard's protobuf is imported when a file is read.
"""

from __future__ import annotations

import logging
import struct
from collections.abc import Mapping
from pathlib import Path

from armstrike.io import atomic_write

__all__ = ["cut_events"]

log = logging.getLogger(__name__)
_HEADER = struct.Struct("<QI")
"""A TFRecord's head: the data's length (uint64) and its masked CRC-32C (uint32); then the data
and its own masked CRC-32C (uint32)."""


def _records(data: bytes) -> tuple[list[tuple[int | None, tuple[str, ...], bytes]], bool]:
    """The TFRecords of an events file's bytes, each as (its event's step, or None where it does
    not parse; its summary's tags; its bytes), and whether the file ends in a record a kill left
    unfinished."""
    from tensorboard.compat.proto.event_pb2 import Event

    records, pos = [], 0
    while pos + _HEADER.size <= len(data):
        length = _HEADER.unpack_from(data, pos)[0]
        start, end = pos + _HEADER.size, pos + _HEADER.size + length + 4
        if end > len(data):
            break
        try:
            event = Event.FromString(data[start:end - 4])
            step: int | None = event.step
            tags = tuple(value.tag for value in event.summary.value)
        except Exception:  # protobuf's DecodeError: a record that is no event, kept as it is
            step, tags = None, ()
        records.append((step, tags, data[pos:end]))
        pos = end
    return records, pos < len(data)


def _last_step(tags: tuple[str, ...], steps: int, axes: Mapping[str, int]) -> int:
    """The last step kept of an event with these tags: that of the first axis (tag prefix) one of
    them starts with, else ``steps``."""
    for prefix, last in axes.items():
        if any(tag.startswith(prefix) for tag in tags):
            return last
    return steps


def cut_events(folder: Path, steps: int, axes: Mapping[str, int] | None = None) -> list[Path]:
    """Cut every TensorBoard events file under ``folder`` back to step ``steps``: the events
    logged at a later step, and a last record that a kill left unfinished, go; the rest stay byte
    for byte (a file with nothing to cut is not touched). Call it before the resumed run's writer
    opens its own file.

    Args:
        folder: searched for ``events.out.tfevents.*`` files, sub-folders included.
        steps: the last step kept.
        axes: for a run that logs some tags on another step axis (``vision train``: batches, and
            epochs for ``eval/``), tag prefix -> the last step kept of the tags that start with it.

    Returns:
        The files cut.
    """
    cut = []
    for path in sorted(Path(folder).rglob("events.out.tfevents.*")):
        records, unfinished = _records(path.read_bytes())
        kept = [record for step, tags, record in records
                if step is None or step <= _last_step(tags, steps, axes or {})]
        if unfinished or len(kept) < len(records):
            atomic_write(path, b"".join(kept))
            cut.append(path)
    if cut:
        log.info("cut %d TensorBoard events files of %s back to step %d", len(cut), folder, steps)
    return cut
