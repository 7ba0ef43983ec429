"""A run folder of ``rl train``: :func:`check_out` (may a new run go there), :class:`RunFolder`,
which opens it for one process and owns its ``config.json`` (one schema, :func:`run_config`,
read with one migration, written at the run's start, at each checkpoint and at its end); and
its learning curve, read back."""

from __future__ import annotations

import csv
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import asdict
from pathlib import Path
from typing import Any

import numpy as np

from armstrike import (
    UserError,
    check_new_run,
    clear_run,
    cpu_model,
    disk_full_is_one_line,
    output_lock,
    read_json,
    remove_temporaries,
    write_json,
)
from rl.env.config import mend_retired
from rl.perception.config import PERCEPTION_FIELDS, EstimateNoise
from rl.spec import RunSpec
from rl.training.config import OffPolicyConfig, PPOConfig, TrainArgs
from rl.training.resume import go_on

__all__ = ["FINE_TUNED", "RunFolder", "check_out", "curve_to", "detector_weights", "learning_curve", "learner", "load_run_config", "recorded_perception",
           "run_config", "run_folder", "train_args_from_json"]


def _is_run(folder: Path) -> bool:
    """Whether ``folder`` holds a run of ``rl train`` (a ``config.json`` that reads as one)."""
    try:
        load_run_config(folder)
    except UserError:
        return False
    return True


def check_out(args: TrainArgs) -> bool:
    """Whether a new run may go into ``--out`` (else one error line) and an earlier run there is
    to be deleted first (``--overwrite``); none of the files the run reads may lie inside it then."""
    inputs = [("--init-from", args.init_from), ("--noise-from", args.noise_from), ("--detector", args.detector),
              ("--native-detector", args.native_detector), ("--window-detector", args.window_detector),
              ("--looks", args.appearance)]
    return check_new_run(args.out, "rl train", _is_run, overwrite=args.overwrite, inputs=inputs)


def detector_weights(spec: RunSpec) -> dict[str, dict[str, str]]:
    """The networks a perceiving run's spec reads, by role (``detector``, ``native``, ``window``),
    each as its checkpoint folder and its weights' SHA-256 (checked against ``detector.json``):
    what a policy trained through them records of them. Empty in oracle mode and for the
    colour stand-in. ``spec``'s checkpoints are the ones :func:`rl.spec.resolve_spec` opened (each
    hashed once, where the runtime's pick has not hashed it already)."""
    det = spec.detector
    if det is None or not det.is_checkpoint:
        return {}
    return {role: {"checkpoint": str(c.folder), "weights_sha256": c.weights_sha256}  # type: ignore[union-attr]
            for role, c in (("detector", det.detector), ("native", det.native), ("window", det.window))
            if c is not None}


def run_config(args: TrainArgs, spec: RunSpec, started: dict[str, Any], versions: dict[str, str],
               code: str) -> dict[str, Any]:
    """What a run resolved at its start, as its ``config.json`` records it (:class:`RunFolder`'s
    schema); ``started``: how it started (``init_from``/``init_timesteps`` or ``warm_start``)."""
    detector = spec.detector
    return {
        "args": asdict(args),
        "env_id": args.env,
        "env_config": asdict(spec.config),
        "perception": asdict(spec.perception),
        **({"looks": {"from": spec.looks_from, "config": asdict(spec.looks)}} if spec.looks is not None else {}),
        "seed": args.seed,
        **({"runtimes": {"detector": detector.backend, "native": detector.native_backend},
            "detectors": detector_weights(spec)} if detector is not None and detector.is_checkpoint else {}),
        **started,
        "versions": versions,
        "cpu": cpu_model(),
        "commit": code,
    }


class RunFolder:
    """The ``config.json`` of a run folder ``path``, written by one owner.

    Its schema: what the run resolved at its start (``args``, ``env_id``, ``env_config``,
    ``perception``, the looks, the seed, the runtimes and detectors' hashes, how it started
    (``init_from``/``init_timesteps`` or ``warm_start``), the versions, the CPU and the commit),
    then ``wall_time_s`` and ``timesteps`` as of the last write, and ``perception_steps`` at the
    end. Each write replaces the file atomically; a run killed between two keeps the last.
    """

    def __init__(self, path: Path) -> None:
        self.path = Path(path)
        self.config_path = self.path / "config.json"
        self._resolved: dict[str, Any] = {}

    @classmethod
    @contextmanager
    def open(cls, args: TrainArgs, new: bool) -> Iterator[RunFolder]:
        """``--out``, made and held by this process for the run (one writer at a time; a full
        disk is one error line saying how to go on). A ``new`` run (not a resume) checks the
        folder again, now that it is this process's, and clears an earlier run there
        (``--overwrite``); a killed run's temporary files are removed."""
        out = args.out
        try:
            out.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise UserError(f"cannot create run folder {out}: {exc.strerror}") from exc
        with output_lock(out):
            if new and check_out(args):
                clear_run(out)
            remove_temporaries(out)
            with disk_full_is_one_line(out, lambda: go_on(out, args.algo)):
                yield cls(out)

    def read(self) -> dict[str, Any]:
        """The file as a dict (:func:`load_run_config`: one error line if it is not a run's)."""
        return load_run_config(self.path)

    def start(self, resolved: dict[str, Any], wall_time_s: float | None = None, timesteps: int | None = None) -> None:
        """Write what the run resolved; a resumed run also keeps its wall time and steps so far
        (until this session's first checkpoint, a kill leaves the earlier ones)."""
        self._resolved = dict(resolved)
        past = {} if timesteps is None else {"wall_time_s": wall_time_s, "timesteps": int(timesteps)}
        self._write(self._resolved | past)

    def checkpoint(self, wall_time_s: float, timesteps: int, **end: Any) -> None:
        """Write the wall time and steps as of now (at a checkpoint; at the end, with ``end``'s entries)."""
        self._write(self._resolved | {"wall_time_s": wall_time_s, "timesteps": int(timesteps)} | end)

    def _write(self, d: dict[str, Any]) -> None:
        write_json(self.config_path, d, indent=2, default=str, allow_nan=False)


def run_folder(run: Path) -> Path:
    """The run folder of a run, of one of its checkpoints (``RUN/checkpoints/ppo_N_steps.zip``)
    or of its final policy (``RUN/model.zip``); an exported policy's JSON is its own (it records
    the run)."""
    run = Path(run)
    if run.suffix != ".zip":
        return run
    return run.parent.parent if run.parent.name == "checkpoints" else run.parent


def load_run_config(run: Path) -> dict[str, Any]:
    """The ``config.json`` of a run folder, as a dict (a missing or corrupt file: one error line);
    of an exported policy (``rl export``'s ``X.json``), the run it records."""
    if Path(run).suffix == ".json":
        meta = read_json(Path(run), "export a policy with `python -m rl export`")
        if not isinstance(meta, dict) or not isinstance(meta.get("run"), dict):
            raise UserError(f"{run}: not a policy exported by `python -m rl export` (it records no run)")
        return meta["run"]
    path = Path(run) / "config.json"
    if not path.is_file():
        raise UserError(f"{run} is not a run folder (no config.json): pass a folder made by `python -m rl train`")
    cfg = read_json(path, invalid_hint="the run's settings are lost: start a new run")
    if not isinstance(cfg, dict) or "args" not in cfg or "env_config" not in cfg:
        raise UserError(f"{path}: not an `rl train` config (no args/env_config): start a new run")
    return cfg


def recorded_perception(run: dict[str, Any]) -> dict[str, Any]:
    """The perception entry of a run's ``config.json`` (``run``; an exported policy's ``run``), as
    recorded: its ``perception``, or what older runs held in ``env_config``."""
    own = run.get("perception")
    if isinstance(own, dict):
        return own
    env = run.get("env_config") or {}
    return {k: v for k, v in env.items() if k in PERCEPTION_FIELDS}


FINE_TUNED = " fine-tuned"
"""What :func:`learner` says of a run that started from another policy (``--init-from``)."""


def learner(run: dict[str, Any]) -> str:
    """A run's learner, as a report's rows name it, from its ``config.json`` (``run``; an exported
    policy's ``run``): its algorithm, then how it started where not from scratch: ``"ppo warm-started
    from the striker"`` (``--warm-start``), ``"ppo fine-tuned through the tracker"`` (``--init-from``
    in a perceiving env; ``"ppo fine-tuned"`` from the state). A fine-tuning names its own stage only."""
    a = run.get("args") or {}
    name = str(a.get("algo", "ppo"))
    if a.get("warm_start") not in (None, "none"):
        name += f" warm-started from the {a['warm_start']}"
    if run.get("init_from") is not None or a.get("init_from") is not None:
        source = recorded_perception(run).get("source") or "oracle"
        name += FINE_TUNED + (f" through the {source}" if source != "oracle" else "")
    return name


def train_args_from_json(d: dict[str, Any], path: Path) -> TrainArgs:
    """The :class:`TrainArgs` of a run's ``config.json`` (``d``, read from ``path``), older names mended."""
    try:
        a = dict(d["args"])
        a["ppo"] = PPOConfig(**{k: tuple(v) if k == "net_arch" else v for k, v in a["ppo"].items()})
        if "noise" in a:
            a["noise"] = EstimateNoise(**a["noise"])
        if a.get("noise_from") is not None:  # the model it read (and scaled) is the env config's
            a["noise"] = EstimateNoise(**recorded_perception(d)["noise"])
        a["noise_from"], a["noise_scale"] = None, 1.0
        if "sac" in a:
            a["sac"] = OffPolicyConfig(**{k: tuple(v) if k == "net_arch" else v for k, v in a["sac"].items()})
        a["out"] = Path(a["out"])
        a["resume"], a["overwrite"] = None, False
        if a.get("init_from") is not None:
            a["init_from"] = Path(a["init_from"])
        return TrainArgs(**mend_retired(a))
    except UserError as exc:  # a value its __post_init__ refuses
        raise UserError(f"{path}: {exc}: mend it or start a new run") from exc
    except (TypeError, KeyError, AttributeError) as exc:
        raise UserError(f"the run's config.json does not fit this rl ({exc}): start a new run") from exc


def learning_curve(run: Path, bin_steps: int = 50_000) -> dict[str, Any]:
    """A run's success through training, from its ``episodes.csv``: the training episodes'
    success rate per ``bin_steps`` env steps, and the evaluations' (``evaluations.npz``).

    A resume from an earlier checkpoint than where the run had logged to drops the dead
    branch: rows logged after the step it resumed at, before the resume. A run started with
    ``--init-from`` counts its steps after those its starting policy had (``init_timesteps``),
    and the starting run's own curve comes first where its folder is still there.

    Returns:
        ``{"steps": bin centres, "train_success": rates, "eval_steps": ..., "eval_success": ...,
        "last_step": the last episode's step}``, and ``init_steps`` (where this fine-tuning
        began) and ``starts`` (where each fine-tuning of the chain began).
    """
    if Path(run).suffix == ".json":  # an exported policy: the curve it recorded
        return dict(load_run_config(run).get("learning") or {"steps": [], "train_success": [], "eval_steps": [],
                                                             "eval_success": [], "last_step": 0})
    rows: list[tuple[int, int]] = []
    path = Path(run) / "episodes.csv"
    if path.is_file():
        with path.open() as f:
            for r in csv.DictReader(f):
                t = int(r["timestep"])
                while rows and rows[-1][0] > t:  # a resume went back: forget what it undid
                    rows.pop()
                rows.append((t, int(r["success"])))
    curve: dict[str, Any] = {"steps": [], "train_success": [], "eval_steps": [], "eval_success": [],
                             "last_step": rows[-1][0] if rows else 0}
    if rows:
        t, s = np.array(rows).T
        bins = t // bin_steps
        for b in np.unique(bins):
            curve["steps"].append(float((b + 0.5) * bin_steps))
            curve["train_success"].append(float(s[bins == b].mean()))
    npz = Path(run) / "evaluations.npz"
    if npz.is_file():
        with np.load(npz) as ev:
            if "successes" in ev.files:
                curve["eval_steps"] = [float(x) for x in ev["timesteps"]]
                curve["eval_success"] = [float(x) for x in ev["successes"].mean(axis=1)]
                curve["eval_reward"] = [float(x) for x in ev["results"].mean(axis=1)]
    cfg = read_json(Path(run) / "config.json") if (Path(run) / "config.json").is_file() else {}
    start, parent = (cfg.get("init_timesteps"), cfg.get("init_from")) if isinstance(cfg, dict) else (None, None)
    if not start:
        return curve
    before: dict[str, Any] = {"steps": [], "train_success": [], "eval_steps": [], "eval_success": []}
    parent = Path(parent) if parent else None
    if parent is not None:  # started from a checkpoint: its run's curve to there
        parent = run_folder(parent)
    if parent is not None and parent.is_dir() and parent.resolve() != Path(run).resolve():
        before = curve_to(learning_curve(parent, bin_steps), start)
    shifted = {k: [x + start for x in curve[k]] for k in ("steps", "eval_steps")}
    rewards = (before.get("eval_reward", []) + curve["eval_reward"]  # where both parts have them (older: none)
               if "eval_reward" in curve and len(before.get("eval_reward", [])) == len(before["eval_steps"]) else None)
    return {"steps": before["steps"] + shifted["steps"], "train_success": before["train_success"] + curve["train_success"],
            "eval_steps": before["eval_steps"] + shifted["eval_steps"],
            "eval_success": before["eval_success"] + curve["eval_success"],
            **({"eval_reward": rewards} if rewards is not None else {}),
            "last_step": curve["last_step"] + start, "init_steps": start,
            "starts": [*before.get("starts", []), start]}


def curve_to(curve: dict[str, Any], last: float) -> dict[str, Any]:
    """A learning curve (:func:`learning_curve`'s) up to env step ``last``: its points, the
    fine-tunings' starts and its last step."""
    cut = dict(curve)
    for steps, values in (("steps", "train_success"), ("eval_steps", "eval_success"), ("eval_steps", "eval_reward")):
        if values not in curve:
            continue
        kept = [(x, y) for x, y in zip(curve.get(steps, []), curve.get(values, []), strict=True) if x <= last]
        cut[steps], cut[values] = [x for x, _ in kept], [y for _, y in kept]
    cut["starts"] = [x for x in curve.get("starts", []) if x <= last]
    cut["last_step"] = min(curve.get("last_step", last), last)
    return cut
