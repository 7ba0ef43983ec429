"""``python -m rl export``: a run's policy as one small, pickle-free file pair to commit or share.

``OUT.json`` is the policy JSON of :mod:`rl.policies.format` (architecture, spaces, the
normalisation statistics' settings, the action curve) plus ``run``: the run's
``config.json`` (env id, env config, recipe, seed, steps, wall time, CPU, commit) and its
learning curve. ``--policy`` may also name one of a run's checkpoints
(``RUN/checkpoints/ppo_N_steps.zip``): its steps are the checkpoint's, its learning curve ends
there, and its wall time is left out (``config.json`` holds the run's when it last stopped,
kept as ``run_wall_time_s`` with ``run_timesteps``). ``OUT.safetensors`` holds the policy's weights and the normalisation
statistics, without the optimizer's state (what acts, not what trains on). ``rl evaluate
--policy OUT.json`` and ``rl level-report --policies OUT.json ...`` take it as they take a run.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Annotated, Any

from armstrike import UserError, renamed
from rl.policies.format import policy_files, read_policy, write_policy
from rl.training.run import curve_to, learning_curve, load_run_config, run_folder

__all__ = ["ExportArgs", "export", "export_policy"]


@dataclass(frozen=True)
class ExportArgs:
    """Write a run's policy as OUT.json and OUT.safetensors (no pickle, no optimizer state)."""

    run: Annotated[Path, renamed("policy", "--run")]
    """Run folder of `python -m rl train`, or one of its checkpoints (RUN/checkpoints/ppo_N_steps.zip)."""
    out: Path
    """The JSON to write (OUT.safetensors beside it), e.g. rl/models/aim_ppo_s0.json."""
    best: bool = False
    """Export best_model (the best evaluation) instead of model (the final policy)."""


def export_policy(run: Path, out: Path, best: bool = False) -> tuple[Path, Path]:
    """Write ``out`` (JSON) and its safetensors from ``run``'s final (or best) policy, or from
    the checkpoint ``run`` names.

    Raises:
        UserError: not a run folder or a run's checkpoint, no policy saved without pickle,
            ``--best`` with a checkpoint, or ``out`` not a .json path.
    """
    out, run = Path(out), Path(run)
    if out.suffix != ".json":
        raise UserError(f"--out {out}: name the JSON to write (e.g. rl/models/aim_ppo_s0.json)")
    checkpoint = run.suffix == ".zip"
    if checkpoint and run.parent.name != "checkpoints":
        raise UserError(f"--policy {run}: pass a run folder or one of its checkpoints (RUN/checkpoints/ppo_N_steps.zip)")
    if checkpoint and best:
        raise UserError(f"--policy {run} --best: a checkpoint is one policy; pass its run folder for best_model")
    folder = run_folder(run)
    cfg = load_run_config(folder)
    zip_path = run if checkpoint else run / ("best_model.zip" if best else "model.zip")
    meta, tensors = read_policy(zip_path)
    slim = {k: v.contiguous() for k, v in tensors.items() if not k.startswith("optimizer.")}
    out.parent.mkdir(parents=True, exist_ok=True)
    run_info: dict[str, Any] = dict(cfg) | {"exported_from": str(zip_path), "learning": learning_curve(folder)}
    if checkpoint:
        steps = int(meta["num_timesteps"])
        run_info |= {"timesteps": steps, "wall_time_s": None, "run_timesteps": cfg.get("timesteps"),
                     "run_wall_time_s": cfg.get("wall_time_s"),
                     "learning": curve_to(run_info["learning"], steps + int(cfg.get("init_timesteps") or 0))}
    if meta.get("optimizer"):
        meta = meta | {"optimizer": {k: v for k, v in meta["optimizer"].items() if k != "param_groups"}
                       | {"state": "not exported"}}
    json_path = write_policy(slim, meta | {"run": run_info}, out)
    weights = policy_files(out)[1]
    return json_path, weights


def export(args: ExportArgs) -> int:
    """Export and print the files' sizes; returns 0."""
    json_path, weights = export_policy(args.run, args.out, args.best)
    size = json_path.stat().st_size + weights.stat().st_size
    print(f"wrote {json_path} and {weights.name} ({size / 1e6:.2f} MB): rl evaluate --policy {json_path}")
    return 0
