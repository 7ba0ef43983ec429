"""TensorBoard events files cut back to a resumed run's checkpoint (:func:`armstrike.cut_events`)."""

from __future__ import annotations

import struct
from pathlib import Path

from armstrike import cut_events


def _scalars(tb: Path) -> dict[str, list[int]]:
    """Each TensorBoard scalar's steps under ``tb``, as TensorBoard reads them."""
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    acc = EventAccumulator(str(tb))
    acc.Reload()
    return {tag: [e.step for e in acc.Scalars(tag)] for tag in acc.Tags()["scalars"]}


def test_cut_events_keeps_the_events_to_the_step_byte_for_byte_and_drops_an_unfinished_record(tmp_path: Path) -> None:
    from torch.utils.tensorboard import SummaryWriter

    with SummaryWriter(str(tmp_path)) as writer:
        for step in (100, 200, 300):
            writer.add_scalar("charts/x", step, step)
    (path,) = tmp_path.glob("events.out.tfevents.*")
    whole = path.read_bytes()
    assert cut_events(tmp_path, 300) == [] and path.read_bytes() == whole  # nothing to cut: not touched
    path.write_bytes(whole + struct.pack("<QI", 64, 0) + b"half")  # a record a kill cut short
    assert cut_events(tmp_path, 200) == [path]
    cut = path.read_bytes()
    assert whole.startswith(cut) and len(cut) < len(whole)  # the rest byte for byte
    assert _scalars(tmp_path)["charts/x"] == [100, 200]


def test_cut_events_cuts_each_step_axis_at_its_own_step(tmp_path: Path) -> None:
    # vision train logs its losses by batch and its evaluations by epoch (3 batches an epoch)
    from torch.utils.tensorboard import SummaryWriter

    with SummaryWriter(str(tmp_path)) as writer:
        for epoch in range(3):
            for batch in range(3):
                writer.add_scalar("losses/train", 1.0, epoch * 3 + batch)
            writer.add_scalar("eval/miou", 0.5, epoch + 1)
    assert cut_events(tmp_path, 5, {"eval/": 2})  # back to the end of epoch 2
    assert _scalars(tmp_path) == {"losses/train": [0, 1, 2, 3, 4, 5], "eval/miou": [1, 2]}
