"""What each epoch of ``vision train`` leaves in its run folder, and what a stopped run says.

After each epoch, ``last/`` (the weights and ``detector.json``, the optimizer's, scheduler's and
RNG's state) is written as a unit (:func:`armstrike.atomic_files`): in a temporary folder, from
which ``best/`` (a better epoch) and ``epochs/epoch-NNN/`` (``--keep-epochs``) are copied, then
renamed into place, the state last. A run stopped anywhere (killed, a full disk) resumes from a
whole ``last/``, and goes through the epoch that did not finish again, as it went the first time.
``history.jsonl`` is written whole from ``last/``'s record after it (and cut back to it when the
run resumes).
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import torch

from armstrike import atomic_files, atomic_write
from vision.checkpoint import (
    CONFIG_NAME,
    WEIGHTS_NAME,
    copy_checkpoint,
    save_checkpoint,
    save_train_state,
)

__all__ = ["LAST_FILES", "go_on", "save_epoch", "write_history"]

LAST_FILES = (WEIGHTS_NAME, CONFIG_NAME, "train_state.safetensors", "train_state.json")
"""The files of ``last/`` (:func:`save_checkpoint`'s, then :func:`save_train_state`'s), renamed into
place in this order: the state, which a resume reads first, last."""


def save_epoch(out: Path, model: torch.nn.Module, config: dict[str, Any], optimizer: torch.optim.Optimizer,
               scheduler: Any, state: dict[str, Any], *, best: bool, keep: bool) -> None:
    """Write the epoch that ``state["epoch"]`` counts into run folder ``out``: ``last/`` as a unit,
    and, copied from it first, ``best/`` where ``best`` and ``epochs/epoch-NNN/`` where ``keep``.

    Args:
        out: the run folder.
        model: the network, its weights to write.
        config: the checkpoint's ``detector.json`` fields (:func:`save_checkpoint`).
        optimizer, scheduler: their state to write (:func:`save_train_state`).
        state: the run's record (``epoch``, ``best_miou``, ``history``).
        best: the epoch is the best so far.
        keep: keep a copy of each epoch (``--keep-epochs``).
    """
    (out / "last").mkdir(exist_ok=True)
    with atomic_files(*(out / "last" / name for name in LAST_FILES)) as unit:
        save_checkpoint(unit, model, config)
        if keep:
            copy_checkpoint(unit, out / "epochs" / f"epoch-{state['epoch']:03d}")
        if best:
            copy_checkpoint(unit, out / "best")
        save_train_state(unit, optimizer, scheduler, state)


def write_history(out: Path, history: list[dict[str, Any]]) -> None:
    """``out/history.jsonl``: one JSON line per epoch of ``history`` (``last/``'s record), whole."""
    atomic_write(out / "history.jsonl", "".join(json.dumps(entry) + "\n" for entry in history))


def go_on(out: Path) -> str:
    """What a run stopped by a full disk keeps, and says to do once space is freed."""
    if (out / "last" / LAST_FILES[-1]).is_file():
        return f"its last epoch is whole in last/; free some space, then go on with `python -m vision train --resume {out}`"
    return "it had finished no epoch yet; free some space, then start it again (with --overwrite)"
