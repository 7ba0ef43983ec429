"""Render a whole dataset, of frames or of sequences: resume, refuse to mix, run shards on a
backend, write the manifest.

The manifest ``dataset.json`` is written first with ``"status": "incomplete"`` (so a later
run knows the config it must match) and rewritten, atomically, with every shard's summary
when the last shard is done. A render holds the folder's lock (:func:`armstrike.output_lock`)
throughout, so a second render into it is refused and a killed one's lock is taken over;
its worker processes die with it (:func:`armstrike.die_with_parent`); a resume trusts a
finished shard only once its files match its ``SHA256SUMS`` (:func:`datagen.shard.verify_shard`)
and renders the others again. A full disk stops it with one error line naming the folder and its
free space (:func:`armstrike.disk_full_is_one_line`); the finished shards stay, and the same
command goes on from them. Rendering is embarrassingly parallel by shard
(:func:`datagen.shard.render_shard`): local worker processes by default, Ray tasks with
``backend="ray"``; the bytes are the same either way. :func:`run_shards` is this machinery,
once, for every :class:`datagen.shard.DatasetKind`.
"""

from __future__ import annotations

import dataclasses
import json
import logging
import multiprocessing as mp
import os
import shutil
import time
from collections.abc import Callable, Iterable
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from dataclasses import dataclass
from pathlib import Path
from typing import Any, TypedDict

import numpy as np

from armstrike import (
    LOCK_NAME,
    UserError,
    die_with_parent,
    disk_full_is_one_line,
    inside,
    output_lock,
    read_json,
    read_jsonl,
    remove_temporaries,
    write_json,
)
from datagen.shard import (
    DatasetKind,
    ShardedJob,
    render_shard,
    shard_dir,
    summarize_shard,
    verify_shard,
)
from sim import class_names_of

__all__ = ["MANIFEST", "RunOptions", "RunReport", "RunResult", "iter_frames", "iter_jsonl", "job_config", "manifest",
           "run_shards", "shard_tables", "write_json_atomic"]

log = logging.getLogger(__name__)
MANIFEST = "dataset.json"


class RunOptions(TypedDict, total=False):
    """How a render runs (none of it changes the bytes): :func:`run_shards`'s keywords, which
    the kinds' render functions pass on; each may be left out."""

    workers: int
    """Local worker processes (``backend="local"``); default 2."""
    backend: str
    """``"local"`` (the default) or ``"ray"``."""
    ray_address: str | None
    """Ray cluster address; None (the default) starts a local Ray."""
    overwrite: bool
    """Replace a dataset made with another config (default False)."""
    progress: Callable[[int, int], Any] | None
    """Called as ``progress(done, total)``, in items (frames, episodes), as items finish."""


@dataclass(frozen=True, kw_only=True)
class RunResult:
    """What a render did, counted in frames; each kind's result adds its own figures."""

    path: Path
    """The dataset folder."""
    frames: int
    """Frames in the dataset."""
    rendered_frames: int
    """Frames rendered by this call (the rest were there already)."""
    seconds: float
    """Wall-clock seconds of this call's rendering."""

    @property
    def frames_per_second(self) -> float:
        """Frames rendered by this call per wall-clock second."""
        return self.rendered_frames / self.seconds if self.seconds > 0 else float("nan")


@dataclass(frozen=True)
class RunReport:
    """What :func:`run_shards` did."""

    manifest: dict[str, Any]
    """The final manifest."""
    rendered: int
    """Items (frames, episodes) rendered by this call (the rest were there already)."""
    seconds: float
    """Wall-clock seconds of this call's rendering."""
    fresh: list[dict]
    """The summaries of the shards this call rendered."""


_OMITTED_WHEN_NONE = ("bucket_xy_range_m",)
"""RenderJob fields added after the first datasets: left out of the manifest while None
(their default, which renders as before), so those datasets' manifests keep their bytes;
:func:`_diff_keys` reads a missing key as None, so they resume as before too."""


def job_config(job: ShardedJob) -> dict[str, Any]:
    """The job as the JSON dict stored in (and compared against) the manifest."""
    config = dataclasses.asdict(job)
    for key in _OMITTED_WHEN_NONE:
        if key in config and config[key] is None:
            del config[key]
    for key in ("markers", "obstacles"):  # SceneConfig's, likewise (the levels without them)
        if isinstance(config.get("scene"), dict) and config["scene"].get(key, 0) is None:
            del config["scene"][key]
    return json.loads(json.dumps(config))


def write_json_atomic(path: Path, obj: Any) -> None:
    """Write ``obj`` as JSON to ``path`` through a temporary file and a rename."""
    write_json(path, obj, indent=1, sort_keys=True)


def manifest(kind: DatasetKind, job: ShardedJob, shards: list[dict] | None) -> dict[str, Any]:
    """The manifest document: the fields every dataset has, and those of ``kind``.

    Args:
        kind: the dataset's kind.
        job: its bytes-deciding config.
        shards: every shard's summary; None while the render is incomplete.
    """
    doc: dict[str, Any] = {
        "format": kind.format_name,
        "format_version": kind.format_version,
        "status": "incomplete" if shards is None else "complete",
        "seed": job.seed,
        job.UNIT: job.n_items,
        "resolution": job.resolution,
        "config": job_config(job),
        "classes": [{"id": i, "name": n} for i, n in enumerate(class_names_of(getattr(job, "scene", None)))],
        "shards": shards or [],
    }
    if shards is not None:
        doc["class_pixels"] = np.sum([s["class_pixels"] for s in shards], axis=0).tolist()
    return {**doc, **kind.manifest(job, shards)}


def _diff_keys(a: dict, b: dict, prefix: str = "") -> list[str]:
    keys = []
    for k in sorted(set(a) | set(b)):
        if isinstance(a.get(k), dict) and isinstance(b.get(k), dict):
            keys += _diff_keys(a[k], b[k], f"{prefix}{k}.")
        elif a.get(k) != b.get(k):
            keys.append(prefix + k)
    return keys


def _prepare(out: Path, job: ShardedJob, overwrite: bool) -> None:
    """Check the folder: create it, or match its manifest, or clear it with ``overwrite``."""
    path = out / MANIFEST
    if path.exists():
        old = read_json(path, invalid_hint="use --overwrite to start again")
        config = old.get("config", {}) if isinstance(old, dict) else None
        differs = _diff_keys(config, job_config(job)) if isinstance(config, dict) else ["config"]
        if differs and not overwrite:
            shown = ", ".join(differs[:4]) + (" ..." if len(differs) > 4 else "")
            raise UserError(
                f"{out} holds a dataset made with another config or seed (differs in: {shown}); "
                "pass --overwrite to replace it or choose another --out"
            )
        if differs:
            shutil.rmtree(out / "shards", ignore_errors=True)
            path.unlink()
    elif out.exists() and any(p.name != LOCK_NAME for p in out.iterdir()):
        if not overwrite:
            raise UserError(f"{out} is not empty and holds no {MANIFEST}: choose an empty folder or pass --overwrite")
        shutil.rmtree(out / "shards", ignore_errors=True)
    try:
        (out / "shards").mkdir(parents=True, exist_ok=True)
        probe = out / f".write-test-{os.getpid()}"
        probe.write_text("")
        probe.unlink()
    except OSError as exc:
        raise UserError(f"cannot write to {out}: {exc.strerror}; choose a writable --out") from exc


def _done_shards(out: Path, kind: DatasetKind, job: ShardedJob) -> set[int]:
    """The shards already finished, each checked against its ``SHA256SUMS``; interrupted
    (``.partial``) shards and finished ones that fail the check are removed, to render again."""
    for partial in (out / "shards").glob("*.partial"):
        shutil.rmtree(partial, ignore_errors=True)  # an interrupted shard is rendered again
    done = set()
    for i in range(job.n_shards):
        folder = shard_dir(out, i)
        if folder.is_symlink():
            raise UserError(f"{folder} is a symbolic link: a dataset's shards are folders inside it; "
                            "remove the link and rerun the command")
        if not folder.exists():
            continue
        problem = verify_shard(folder, [name for _, name in kind.tables])
        if problem is None:
            done.add(i)
            continue
        log.warning("%s: %s; rendering shard %d again", folder, problem, i)
        shutil.rmtree(folder)
    return done


_COUNTER = None


def _init_worker(counter, parent: int) -> None:
    global _COUNTER
    die_with_parent(parent=parent)  # a killed render's workers must not go on writing into its folder
    _COUNTER = counter


def _pool_task(kind: DatasetKind, job: ShardedJob, root: str, shard: int) -> dict:
    return render_shard(kind, job, root, shard, _COUNTER)


def _units(job: ShardedJob, shard: int) -> int:
    start, stop = job.shard_range(shard)
    return stop - start


def _run_local(kind: DatasetKind, job: ShardedJob, out: Path, todo: list[int], workers: int,
               tick: Callable[[int], None]) -> list[dict]:
    if workers == 1:
        results = []
        for shard in todo:
            results.append(render_shard(kind, job, out, shard, None))
            tick(_units(job, shard))
        return results
    ctx = mp.get_context("spawn")
    counter = ctx.Value("q", 0)
    results, seen = [], 0
    with ProcessPoolExecutor(workers, mp_context=ctx, initializer=_init_worker,
                             initargs=(counter, os.getpid())) as pool:
        pending = {pool.submit(_pool_task, kind, job, str(out), s) for s in todo}
        try:
            while pending:
                finished, pending = wait(pending, timeout=0.25, return_when=FIRST_COMPLETED)
                results += [f.result() for f in finished]
                now = counter.value
                tick(now - seen)
                seen = now
        except BaseException:  # interrupted or a shard failed: start no more shards
            pool.shutdown(wait=True, cancel_futures=True)
            raise
    return results


def _run_ray(kind: DatasetKind, job: ShardedJob, out: Path, todo: list[int], address: str | None,
             tick: Callable[[int], None]) -> list[dict]:
    try:
        import ray
    except ImportError as exc:
        raise UserError("--backend ray needs Ray: pip install 'armstrike[ray]' (or use --backend local)") from exc
    ray.init(address=address, ignore_reinit_error=True, include_dashboard=False, log_to_driver=False)
    task = ray.remote(render_shard)
    refs = {task.remote(kind, job, str(out), s, None): s for s in todo}
    results = []
    while refs:
        ready, _ = ray.wait(list(refs), num_returns=1)
        for ref in ready:
            shard = refs.pop(ref)
            results.append(ray.get(ref))
            tick(_units(job, shard))
    return results


def run_shards(
    kind: DatasetKind,
    job: ShardedJob,
    out: Path,
    *,
    workers: int = 2,
    backend: str = "local",
    ray_address: str | None = None,
    overwrite: bool = False,
    progress: Callable[[int, int], Any] | None = None,
) -> RunReport:
    """Render (or finish) the dataset ``job`` of ``kind`` into ``out``.

    Takes ``out``'s lock (:func:`armstrike.output_lock`: another live render there is
    refused), prepares ``out`` (refusing to mix configs unless ``overwrite``), writes the
    incomplete manifest, drops interrupted ``.partial`` shards and finished ones whose files
    do not match their ``SHA256SUMS``, renders the missing shards on the backend, and
    rewrites the manifest with every shard's summary.

    Args:
        kind: what the dataset's items render and write.
        job: its bytes-deciding config; :func:`job_config` of it is the manifest's ``config``.
        out: the dataset folder.
        workers, backend, ray_address, overwrite, progress: :class:`RunOptions`.

    Returns:
        A :class:`RunReport`. Raises :class:`armstrike.UserError` for bad input, for a
        folder another render is writing, and for a full disk (one line naming ``out``).
    """
    if backend not in ("local", "ray"):
        raise UserError(f"unknown --backend {backend!r}: use local or ray")
    with output_lock(out), disk_full_is_one_line(out, _GO_ON):
        return _run_locked(kind, job, out, workers, backend, ray_address, overwrite, progress)


_GO_ON = ("the finished shards are whole; free some space, then run the same command again: it goes on from "
          "them")


def _run_locked(kind: DatasetKind, job: ShardedJob, out: Path, workers: int, backend: str,
                ray_address: str | None, overwrite: bool, progress: Callable[[int, int], Any] | None) -> RunReport:
    """:func:`run_shards` once the folder is this process's."""
    remove_temporaries(out, recursive=False)  # a killed render's manifest write (its shards are .partial)
    _prepare(out, job, overwrite)
    if not (out / MANIFEST).exists():
        write_json_atomic(out / MANIFEST, manifest(kind, job, None))
    done = _done_shards(out, kind, job)
    todo = [i for i in range(job.n_shards) if i not in done]
    done_units = sum(_units(job, i) for i in done)
    state = {"done": done_units}

    def tick(n: int) -> None:
        state["done"] += n
        if progress is not None:
            progress(state["done"], job.n_items)

    tick(0)
    t0 = time.perf_counter()
    if backend == "local":
        fresh = _run_local(kind, job, out, todo, workers, tick)
    else:
        fresh = _run_ray(kind, job, out, todo, ray_address, tick)
    seconds = time.perf_counter() - t0
    doc = manifest(kind, job, [summarize_shard(kind, job, out, i) for i in range(job.n_shards)])
    write_json_atomic(out / MANIFEST, doc)
    return RunReport(doc, job.n_items - done_units, seconds, fresh)


def iter_jsonl(path: Path) -> Iterable[dict]:
    """The JSON objects of a JSON-lines file (:func:`armstrike.read_jsonl`: one line naming the
    line that is not one, or the file, missing)."""
    yield from read_jsonl(path)


def shard_tables(root: Path, key: str = "meta") -> Iterable[Path]:
    """Each shard's table ``key`` (``"meta"``, ``"episodes_meta"``) of dataset ``root``, in
    order: paths read from its manifest, each checked to lie inside ``root``."""
    path = root / MANIFEST
    doc = read_json(path, missing_hint=f"is {root} a dataset folder?")
    shards = doc.get("shards") if isinstance(doc, dict) else None
    if not isinstance(shards, list):
        raise UserError(f"{path}: no list of shards: render the dataset again")
    for i, shard in enumerate(shards):
        if not isinstance(shard, dict):
            raise UserError(f"{path}: shards[{i}] is not an object: render the dataset again")
        yield inside(root, shard.get(key), f"{path}: shards[{i}].{key}")


def iter_frames(root: Path) -> Iterable[dict]:
    """Every frame's metadata line of a finished dataset, in index order."""
    for table in shard_tables(root):
        yield from iter_jsonl(table)
