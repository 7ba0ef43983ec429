"""What ``rl train --resume`` reads of a run that stopped, and what it cuts back.

- :func:`latest_checkpoint`: the newest complete checkpoint, the one a resume goes on from;
- :func:`go_on`: what a run stopped by a full disk says to do next.

The TensorBoard events logged after the checkpoint (the dead branch) are cut by
:func:`armstrike.events.cut_events`, ``episodes.csv`` and ``evaluations.npz`` by their callbacks
(:mod:`rl.training.callbacks`).
"""

from __future__ import annotations

import logging
from pathlib import Path

from armstrike import UserError
from rl.policies.format import policy_files

__all__ = ["go_on", "latest_checkpoint"]

log = logging.getLogger(__name__)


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
