"""CLI plumbing shared by every armstrike package, and nothing else.

The bottom layer: it imports none of ``kinematics``, ``sim``, ``datagen``, ``vision``
or ``rl`` (an import-linter contract keeps it so), and only the standard library
at import time (tyro and tqdm are imported when used).

- :class:`UserError`, :func:`run_cli`: errors a user can fix, and the ``python -m PKG`` runner.
- :func:`read_json`: JSON files a user can break, read with a one-line error.
- :func:`atomic_write`, :func:`write_json`, :func:`atomic_path`: temporary file, then rename;
  :func:`atomic_files`: a set of files (a checkpoint) as a unit; :func:`remove_temporaries`: those
  that a killed writer left, removed by the folder's next writer.
- :func:`disk_full_is_one_line`, :func:`disk_full_error`, :func:`is_disk_full`: a full disk as one
  line naming the folder and its free space.
- :func:`cut_events`: TensorBoard events files cut back to a resumed run's checkpoint.
- :func:`output_lock`, :class:`OutputLock`: one writer per output folder;
  :func:`die_with_parent`: its worker processes end with it.
- :func:`check_new_run`, :func:`clear_run`, :func:`folder_contents`: a writer refuses a folder
  it did not make (``--resume`` or ``--overwrite`` for one of its runs), before its first ``mkdir``;
  :func:`probe_out`: an output folder proved writable before the work that fills it.
- :func:`inside`, :func:`read_png`: follow a folder's own paths without leaving it; PNGs that decode.
- :func:`check_finite`, :func:`check_range`, :func:`check_at_least`, :func:`check_choice`: a
  value a user gave, refused in one line when out of range.
- :func:`progress`: a tqdm bar that does not flood a log that is not a terminal.
- :func:`cpu_model`, :func:`commit`, :func:`machine_line`: the machine and commit a figure names;
  :func:`available_memory_mib`: its free memory, for bounds on counts.
- :func:`pyplot`: matplotlib for writing plot files (Agg, unless a notebook chose a backend).
"""

from armstrike.checks import check_at_least, check_choice, check_finite, check_range
from armstrike.cli import UserError, read_json, renamed, run_cli
from armstrike.disk import disk_full_error, disk_full_is_one_line, is_disk_full
from armstrike.events import cut_events
from armstrike.folders import check_new_run, clear_run, folder_contents, probe_out
from armstrike.io import (
    atomic_files,
    atomic_path,
    atomic_write,
    file_sha256,
    is_temporary,
    remove_temporaries,
    write_json,
)
from armstrike.lock import LOCK_NAME, OutputLock, die_with_parent, output_lock
from armstrike.machine import available_memory_mib, commit, cpu_model, machine_line
from armstrike.plotting import pyplot
from armstrike.progress import progress, stderr_is_terminal
from armstrike.reading import inside, read_jsonl, read_png

__all__ = [
    "LOCK_NAME",
    "OutputLock",
    "UserError",
    "atomic_files",
    "atomic_path",
    "atomic_write",
    "file_sha256",
    "available_memory_mib",
    "check_at_least",
    "check_choice",
    "check_finite",
    "check_new_run",
    "check_range",
    "cut_events",
    "clear_run",
    "commit",
    "cpu_model",
    "die_with_parent",
    "disk_full_error",
    "disk_full_is_one_line",
    "folder_contents",
    "inside",
    "is_disk_full",
    "is_temporary",
    "machine_line",
    "output_lock",
    "probe_out",
    "progress",
    "pyplot",
    "read_json",
    "read_jsonl",
    "read_png",
    "remove_temporaries",
    "renamed",
    "run_cli",
    "stderr_is_terminal",
    "write_json",
]
