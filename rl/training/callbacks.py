"""The callbacks of ``python -m rl train`` (SB3 style: each overrides its hooks only).

- :class:`EpisodeLog`: every finished training episode into ``episodes.csv`` (Fig. 8), the
  ``charts/`` scalars to TensorBoard, and a progress line a minute into a log file;
- :class:`KeptEval`: SB3's ``EvalCallback`` that keeps a resumed run's earlier evaluations;
- :class:`Checkpoint` and :class:`SaveBest`: each checkpoint and each new best model
  (``best_model.zip``) written as a unit by :func:`save_checkpoint`: SB3's zip, its policy also as
  safetensors and JSON (:func:`rl.policies.format.save_policy`) and, at a checkpoint, an off-policy
  model's replay buffer, so that a resumed SAC or TQC run goes on with its experience;
- :class:`Curriculum`: the training envs' ranges grown from a fraction of the level's to all of it;
- :class:`TrialReport`: an `rl tune` trial's evaluations reported to Optuna, and its pruning.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
from stable_baselines3.common.callbacks import BaseCallback, CheckpointCallback, EvalCallback

from armstrike import (
    atomic_files,
    atomic_path,
    atomic_write,
    disk_full_error,
    is_disk_full,
    stderr_is_terminal,
)
from armstrike.progress import LOG_INTERVAL_S
from rl.policies.format import policy_files, save_policy
from rl.training.config import TrainArgs
from rl.training.run import run_folder

__all__ = ["Checkpoint", "Curriculum", "EpisodeLog", "KeptEval", "SaveBest", "TrialReport", "replay_buffer_for",
           "run_callbacks", "save_checkpoint"]


class EpisodeLog(BaseCallback):
    """Append each finished training episode to ``path`` (``timestep, reward, success, length``);
    log ``charts/success_rate`` and ``charts/episode_reward`` (the last 100 episodes) at each
    rollout's end. Through perception it also counts the steps that rendered a tracker window
    and those that read a full frame (the sensors' ``info["window"]`` and ``info["detected"]``):
    :attr:`perception`, and ``perception/windowed_share`` and ``perception/full_frame_share``.

    Args:
        path: the CSV file (appended to, after the rows past the step the training starts at,
            which a resume undoes, are cut; its header written when new). Each row is written
            at once, unbuffered: a write that fails (a full disk) leaves nothing pending, and a
            row it left unfinished is cut by the resume.
        progress_lines: print a progress line at most every :data:`LOG_INTERVAL_S` (for a log
            file, where a progress bar would not show).
    """

    def __init__(self, path: Path, progress_lines: bool = False) -> None:
        super().__init__()
        self.path, self.progress_lines = Path(path), progress_lines
        self._recent: list[tuple[float, bool]] = []
        self.perception = {"steps": 0, "windowed": 0, "full_frames": 0}
        """Env steps seen through perception, of which windowed and of which full frames."""

    def _on_training_start(self) -> None:
        self._t0 = self._last_line = time.perf_counter()
        new = not self.path.exists()
        if not new:
            cut_log(self.path, self.num_timesteps)
        self._file = self.path.open("ab", buffering=0)
        if new:
            self._write("timestep,reward,success,length")
        self._recent = []

    def _write(self, row: str) -> None:
        """Append ``row`` and CSV's line end to the file, whole (a failed write names the file)."""
        data = memoryview(f"{row}\r\n".encode())
        try:
            while data:
                data = data[self._file.write(data):]
        except OSError as exc:
            exc.filename = str(self.path)
            raise

    def _on_step(self) -> bool:
        for info, done in zip(self.locals["infos"], self.locals["dones"], strict=True):
            if "detected" in info:  # a perceiving env's sensor
                window = bool(info.get("window"))
                self.perception["steps"] += 1
                self.perception["windowed"] += window
                self.perception["full_frames"] += bool(info["detected"]) and not window
            if done and "episode" in info:
                ep = info["episode"]
                succ = bool(info.get("is_success", False))
                self._write(f"{self.num_timesteps},{ep['r']:.4f},{int(succ)},{ep['l']}")
                self._recent = (self._recent + [(float(ep["r"]), succ)])[-100:]
        return True

    def _on_rollout_end(self) -> None:
        now = time.perf_counter()
        if self.progress_lines and now - self._last_line >= LOG_INTERVAL_S:
            self._last_line = now  # a log file gets a line a minute instead of a bar
            rate = 100 * np.mean([s for _, s in self._recent]) if self._recent else float("nan")
            print(f"train: {self.num_timesteps} steps, {now - self._t0:.0f} s, success (last 100 "
                  f"episodes) {rate:.0f} %", flush=True)
        if self._recent:
            self.logger.record("charts/success_rate", float(np.mean([s for _, s in self._recent])))
            self.logger.record("charts/episode_reward", float(np.mean([r for r, _ in self._recent])))
        if self.perception["steps"]:
            for key, tag in (("windowed", "windowed_share"), ("full_frames", "full_frame_share")):
                self.logger.record(f"perception/{tag}", self.perception[key] / self.perception["steps"])

    def _on_training_end(self) -> None:
        self._file.close()


def cut_log(path: Path, steps: int) -> None:
    """Cut a CSV log whose first column is the env step (``episodes.csv``) back to ``steps``:
    the rows logged later, and a last row that a kill left unfinished, go; the rest stay byte
    for byte. A resume from the checkpoint at ``steps`` logs its own rows after them."""
    lines = path.read_bytes().splitlines(keepends=True)

    def kept(line: bytes) -> bool:
        try:
            return line.endswith(b"\n") and int(line.split(b",", 1)[0]) <= steps
        except ValueError:
            return False

    cut = lines[:1] + [line for line in lines[1:] if kept(line)]
    if cut != lines:
        atomic_write(path, b"".join(cut))


class KeptEval(EvalCallback):
    """SB3's ``EvalCallback`` that, on a resume, keeps the run's earlier evaluations (up to the
    step it resumes at; ``evaluations.npz`` is cut back to them at once) and its best mean reward,
    so that neither the curve nor ``best_model.zip`` forgets the part before the resume.

    Each evaluation's ``evaluations.npz`` (which SB3 writes in place) is written to a temporary
    file and renamed into place once the evaluation's best model is written too: a kill or a full
    disk leaves the file of the evaluation before, whole, and no evaluation recorded whose new best
    model is missing (a resume would not write it again).

    Args: those of ``EvalCallback``; ``log_path`` is the run folder.
    """

    def _on_step(self) -> bool:
        if self.log_path is None or not (self.eval_freq > 0 and self.n_calls % self.eval_freq == 0):
            return super()._on_step()
        own = self.log_path  # EvalCallback's LOG_PATH/evaluations, to which np.savez adds .npz
        with atomic_path(Path(own).with_suffix(".npz")) as tmp:
            self.log_path = str(tmp.with_suffix(""))
            try:
                return super()._on_step()
            finally:
                self.log_path = own

    def _init_callback(self) -> None:
        super()._init_callback()
        path = Path(str(self.log_path)).with_suffix(".npz")  # EvalCallback's own: LOG_PATH/evaluations.npz
        if not path.exists():
            return
        with np.load(path) as old:
            keep = old["timesteps"] <= self.model.num_timesteps
            kept = {k: old[k][keep] for k in old.files}
        if not keep.all():  # cut back now, not at the next evaluation: so is a run killed before it
            if keep.any():
                with atomic_path(path) as tmp:
                    np.savez(tmp, **kept)
            else:
                path.unlink()
        if not keep.any():
            return
        self.evaluations_timesteps = [int(t) for t in kept["timesteps"]]
        self.evaluations_results = [list(r) for r in kept["results"]]
        self.evaluations_length = [list(n) for n in kept["ep_lengths"]]
        if "successes" in kept:
            self.evaluations_successes = [list(s) for s in kept["successes"]]
        self.best_mean_reward = float(max(np.mean(r) for r in self.evaluations_results))


class Checkpoint(CheckpointCallback):
    """SB3's ``CheckpointCallback`` whose checkpoints are written whole or not at all
    (:func:`save_checkpoint`): ``ppo_N_steps.zip`` with its policy without pickle
    (``ppo_N_steps.safetensors`` and ``.json``) and, for an off-policy model (SAC, TQC), its replay
    buffer (``sac_replay_buffer_N_steps.pkl``; only the latest is kept, as a resume needs no
    other). ``action_power``: the action curve the model trains through, which its policy records.
    ``on_save(steps)`` runs after each checkpoint (the run records its wall time to it)."""

    def __init__(self, *args: Any, action_power: float, on_save: Callable[[int], None] | None = None,
                 **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self.action_power, self.on_save = float(action_power), on_save

    def _on_step(self) -> bool:
        if self.n_calls % self.save_freq == 0:
            buffer = (Path(self._checkpoint_path("replay_buffer_", extension="pkl"))
                      if getattr(self.model, "replay_buffer", None) is not None else None)
            save_checkpoint(self.model, Path(self._checkpoint_path(extension="zip")), self.action_power, buffer)
            if self.on_save is not None:
                self.on_save(int(self.num_timesteps))
        return True


def replay_buffer_for(checkpoint: Path, algo: str, steps: int) -> Path:
    """Where the replay buffer of the checkpoint at ``steps`` is kept, for the run whose
    checkpoint (or final ``model.zip``) is ``checkpoint``."""
    folder = checkpoint.parent if checkpoint.parent.name == "checkpoints" else checkpoint.parent / "checkpoints"
    return folder / f"{algo}_replay_buffer_{steps}_steps.pkl"


def save_checkpoint(model: Any, zip_path: Path, action_power: float, replay_buffer: Path | None = None) -> None:
    """Write ``model`` as one unit: SB3's zip at ``zip_path``, its policy without pickle beside it
    (``X.safetensors``, ``X.json``: the weights, any VecNormalize statistics and the action curve
    ``action_power`` it trains through) and its replay
    buffer at ``replay_buffer`` (then the older buffers beside it go: a resume needs the latest
    only). All are written in a temporary folder, then renamed into place, the zip last
    (:func:`armstrike.atomic_files`): a checkpoint is complete or absent.

    Raises:
        UserError: the disk is full (one line: the folder and its free space; the run's earlier
            checkpoints are left as they were).
    """
    json_path, weights = policy_files(zip_path)
    files = [*([replay_buffer] if replay_buffer is not None else []), weights, json_path, zip_path]
    if replay_buffer is not None:
        replay_buffer.parent.mkdir(parents=True, exist_ok=True)
    try:
        with atomic_files(*files) as tmp:
            model.save(tmp / zip_path.name)
            save_policy(model, tmp / zip_path.name, action_power)
            if replay_buffer is not None:
                model.save_replay_buffer(tmp / replay_buffer.name)
    except Exception as exc:
        if not is_disk_full(exc):
            raise
        raise disk_full_error(zip_path.parent, zip_path.stem, "none of its files were kept, the earlier checkpoints "
                              "are whole; free some space, then go on with `python -m rl train --resume "
                              f"{run_folder(zip_path)}`") from exc
    if replay_buffer is not None:
        prefix = replay_buffer.name.split("_replay_buffer_")[0]
        for old in replay_buffer.parent.glob(f"{prefix}_replay_buffer_*_steps.pkl"):
            if old != replay_buffer:
                old.unlink(missing_ok=True)


class Curriculum(BaseCallback):
    """Grow the training envs' ranges from ``start`` of the level's to all of it, linearly over
    the first ``steps`` env steps of the run (the envs' ``set_range_scale``), in ``levels``
    even stages so that the workers are told rarely; the evaluations stay on the whole level.
    A resumed run picks up at its own step count. Logs ``charts/range_scale``."""

    def __init__(self, start: float, steps: int, levels: int = 20) -> None:
        super().__init__()
        self.start, self.steps, self.levels = start, steps, levels
        self.scale: float | None = None

    def scale_at(self, timesteps: int) -> float:
        """The ranges' fraction after ``timesteps`` env steps."""
        stage = min(self.levels, timesteps * self.levels // max(self.steps, 1))
        return self.start + (1.0 - self.start) * stage / self.levels

    def prime(self, venv: Any, timesteps: int) -> None:
        """Set ``venv``'s ranges for a run at ``timesteps`` before its first reset (SB3's
        ``learn`` resets the envs before any callback runs)."""
        self.scale = self.scale_at(timesteps)
        venv.env_method("set_range_scale", self.scale)

    def _on_step(self) -> bool:
        scale = self.scale_at(self.num_timesteps)
        if scale != self.scale:
            self.training_env.env_method("set_range_scale", scale)
            self.scale = scale
            self.logger.record("charts/range_scale", scale)
        return True


class SaveBest(BaseCallback):
    """Write each new best model to ``zip_path`` (``best_model.zip``) as a unit with its policy
    without pickle (``best_model.safetensors`` and ``.json``, VecNormalize statistics and all):
    :func:`save_checkpoint`. It is ``EvalCallback``'s ``callback_on_new_best``, the callback given no
    ``best_model_save_path`` of its own (SB3 would write the zip alone, in place)."""

    def __init__(self, zip_path: Path, action_power: float) -> None:
        super().__init__()
        self.zip_path, self.action_power = Path(zip_path), float(action_power)

    def _on_step(self) -> bool:
        save_checkpoint(self.model, self.zip_path, self.action_power)
        return True


class TrialReport(BaseCallback):
    """``EvalCallback``'s ``callback_after_eval`` in an `rl tune` trial: report each evaluation's
    success rate to the Optuna ``trial`` (step: the evaluation's index) and stop the training
    when the pruner says so.

    Attributes:
        history: each evaluation's success rate.
        pruned: whether the pruner stopped it.
    """

    def __init__(self, trial: Any) -> None:
        super().__init__()
        self.trial, self.pruned = trial, False
        self.history: list[float] = []

    def _on_step(self) -> bool:
        successes = getattr(self.parent, "evaluations_successes", None)
        if not successes:
            return True
        self.history.append(float(np.mean(successes[-1])))
        self.trial.report(self.history[-1], len(self.history) - 1)
        self.trial.set_user_attr("timesteps", int(self.num_timesteps))
        if self.trial.should_prune():
            self.pruned = True
            return False
        return True


def run_callbacks(args: TrainArgs, out: Path, venv: Any, eval_env: Any, timesteps: int, after_eval: Any = None,
                  on_checkpoint: Any = None) -> list[Any]:
    """A run's callbacks: the curriculum (primed at ``timesteps``, the model's steps so far),
    episodes.csv, checkpoints and evaluations (kept across a resume; none where ``eval_env`` is
    None: no evaluation falls in the run). ``after_eval``: SB3's
    ``callback_after_eval``, e.g. a tuning trial's pruning; ``on_checkpoint(steps)``: after each
    checkpoint."""
    n = args.n_envs
    curriculum = [Curriculum(args.curriculum_start, args.curriculum_steps)] if args.curriculum_steps else []
    for cb in curriculum:
        cb.prime(venv, timesteps)
    return [
        *curriculum,
        EpisodeLog(out / "episodes.csv", progress_lines=args.progress and not stderr_is_terminal()),
        Checkpoint(max(args.checkpoint_freq // n, 1), str(out / "checkpoints"), name_prefix=args.algo,
                   action_power=args.action_power, on_save=on_checkpoint),
        *([KeptEval(eval_env, n_eval_episodes=args.eval_episodes, eval_freq=max(args.eval_freq // n, 1),
                    log_path=str(out), deterministic=True, verbose=0,
                    callback_on_new_best=SaveBest(out / "best_model.zip", args.action_power),
                    callback_after_eval=after_eval)] if eval_env is not None else []),
    ]
