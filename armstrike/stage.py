"""One stage of ``make reproduce`` (``dvc.yaml``): ``python -m armstrike.stage OUT [--resume CMD|same] -- CMD...``.

The stage's output folder ``OUT`` remembers the command that fills it (``OUT/stage.json``; the
command writes into folders inside ``OUT``):

- the same command, not finished (the stage was killed): it goes on with ``--resume``'s
  command (``vision train --resume RUN``), or with the same command again where ``--resume
  same`` says the command goes on by itself (``datagen render``, a loop of ``rl train --resume``);
  without ``--resume`` (a tool that cannot go on, such as a report) ``OUT`` starts over;
- another command, or none yet (its inputs changed, or a first run): ``OUT`` starts over;
- the same command, finished: nothing to do.

DVC reruns a stage when its command, its code or its inputs' hashes change, and keeps its
output (``persist``) so that a killed stage can resume here. ``stage.json`` ends with what
the results page cites: the command, the commit, the CPU model, the cores and the wall time.
"""

from __future__ import annotations

import json
import os
import shlex
import shutil
import subprocess
import sys
import time
from pathlib import Path

from armstrike.io import write_json
from armstrike.machine import commit, cpu_model

__all__ = ["RECORD", "main", "read_record"]

RECORD = "stage.json"
"""The file in a stage's output folder that records its command and, once done, its provenance."""


def read_record(out: Path) -> dict | None:
    """``OUT/stage.json`` as a dict, or None where there is none (or it does not read)."""
    try:
        d = json.loads((Path(out) / RECORD).read_text())
    except (OSError, ValueError):
        return None
    return d if isinstance(d, dict) else None


def _write(out: Path, d: dict) -> None:
    write_json(out / RECORD, d, indent=2)


def main(argv: list[str]) -> int:
    if "--" not in argv or argv.index("--") < 1 or argv.index("--") == len(argv) - 1:
        print("usage: python -m armstrike.stage OUT [--resume CMD|same] -- CMD ...", file=sys.stderr)
        return 2
    i = argv.index("--")
    head, cmd = argv[:i], argv[i + 1:]
    out = Path(head[0])
    resume = None
    if len(head) == 3 and head[1] == "--resume":
        resume = shlex.split(head[2]) or None
    elif len(head) != 1:
        print("usage: python -m armstrike.stage OUT [--resume CMD|same] -- CMD ...", file=sys.stderr)
        return 2
    line = shlex.join(cmd)
    rec = read_record(out)
    if rec is not None and rec.get("command") == line and rec.get("done"):
        print(f"{out}: done already ({line})")
        return 0
    again = rec is not None and rec.get("command") == line and resume is not None
    if not again and out.exists():
        shutil.rmtree(out)  # its inputs changed, or it was killed and cannot go on: start over
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.monotonic()
    spent = float(rec.get("wall_time_s", 0.0)) if again and rec is not None else 0.0
    _write(out, {"command": line, "done": False, "wall_time_s": spent})
    run = resume if again and resume != ["same"] else cmd
    print(("going on: " if again else "") + shlex.join(run), flush=True)
    code = subprocess.run(run, check=False).returncode
    wall = spent + time.monotonic() - t0
    if code != 0:
        _write(out, {"command": line, "done": False, "wall_time_s": wall})
        return code
    _write(out, {"command": line, "done": True, "wall_time_s": round(wall, 1), "commit": commit(),
                 "cpu": cpu_model(), "cores": len(os.sched_getaffinity(0))})
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
