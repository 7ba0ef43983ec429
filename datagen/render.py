"""Render a whole dataset: resume, refuse to mix, run shards on a backend, write the manifest.

The manifest ``dataset.json`` is written first with ``"status": "incomplete"``
(so a later run knows the config it must match) and rewritten, atomically, with
every shard's hash when the last shard is done. Rendering is embarrassingly
parallel by shard: local worker processes by default, Ray tasks with
``backend="ray"``; the bytes are the same either way.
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
from typing import Any

import numpy as np

from armstrike import UserError, read_json, write_json
from datagen.shard import (
    DEPTH_SCALE_M,
    FORMAT_NAME,
    FORMAT_VERSION,
    RenderJob,
    render_shard,
    shard_dir,
    summarize_shard,
)
from sim import CLASS_NAMES

__all__ = ["RenderResult", "iter_frames", "job_config", "render_dataset", "run_shards", "write_json_atomic"]

log = logging.getLogger(__name__)
MANIFEST = "dataset.json"


@dataclass(frozen=True)
class RenderResult:
    """What a render did."""

    path: Path
    frames: int
    rendered_frames: int
    seconds: float
    class_fraction: dict[str, float]

    @property
    def frames_per_second(self) -> float:
        """Frames rendered by this call per wall-clock second."""
        return self.rendered_frames / self.seconds if self.seconds > 0 else float("nan")


_OMITTED_WHEN_NONE = ("bucket_xy_range_m",)
"""RenderJob fields added after the first datasets: left out of the manifest while None
(their default, which renders as before), so those datasets' manifests keep their bytes;
:func:`_diff_keys` reads a missing key as None, so they resume as before too."""


def job_config(job: Any) -> dict[str, Any]:
    """The job as the JSON dict stored in (and compared against) the manifest."""
    config = dataclasses.asdict(job)
    for key in _OMITTED_WHEN_NONE:
        if key in config and config[key] is None:
            del config[key]
    return json.loads(json.dumps(config))


def write_json_atomic(path: Path, obj: Any) -> None:
    """Write ``obj`` as JSON to ``path`` through a temporary file and a rename."""
    write_json(path, obj, indent=1, sort_keys=True)


def _manifest(job: RenderJob, shards: list[dict] | None) -> dict[str, Any]:
    doc: dict[str, Any] = {
        "format": FORMAT_NAME,
        "format_version": FORMAT_VERSION,
        "status": "incomplete" if shards is None else "complete",
        "seed": job.seed,
        "frames": job.frames,
        "resolution": job.resolution,
        "config": job_config(job),
        "classes": [{"id": i, "name": n} for i, n in enumerate(CLASS_NAMES)],
        "depth_scale_m": DEPTH_SCALE_M if job.depth else None,
        "shards": shards or [],
    }
    if shards is not None:
        pixels = np.sum([s["class_pixels"] for s in shards], axis=0)
        doc["class_pixels"] = pixels.tolist()
        doc["class_fraction"] = {n: float(p / pixels.sum()) for n, p in zip(CLASS_NAMES, pixels, strict=True)}
    return doc


def _diff_keys(a: dict, b: dict, prefix: str = "") -> list[str]:
    keys = []
    for k in sorted(set(a) | set(b)):
        if isinstance(a.get(k), dict) and isinstance(b.get(k), dict):
            keys += _diff_keys(a[k], b[k], f"{prefix}{k}.")
        elif a.get(k) != b.get(k):
            keys.append(prefix + k)
    return keys


def _prepare(out: Path, job: Any, overwrite: bool) -> None:
    """Check the folder: create it, or match its manifest, or clear it with ``overwrite``."""
    manifest = out / MANIFEST
    if manifest.exists():
        old = read_json(manifest, invalid_hint="use --overwrite to start again")
        differs = _diff_keys(old.get("config", {}), job_config(job))
        if differs and not overwrite:
            shown = ", ".join(differs[:4]) + (" ..." if len(differs) > 4 else "")
            raise UserError(
                f"{out} holds a dataset made with another config or seed (differs in: {shown}); "
                "pass --overwrite to replace it or choose another --out"
            )
        if differs:
            shutil.rmtree(out / "shards", ignore_errors=True)
            manifest.unlink()
    elif out.exists() and any(out.iterdir()):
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


def _done_shards(out: Path, job: Any) -> set[int]:
    for partial in (out / "shards").glob("*.partial"):
        shutil.rmtree(partial, ignore_errors=True)  # an interrupted shard is rendered again
    return {
        i for i in range(job.n_shards)
        if (shard_dir(out, i) / "SHA256SUMS").exists() and (shard_dir(out, i) / "meta.jsonl").exists()
    }


_COUNTER = None

ShardFn = Callable[[Any, "str | Path", int, Any], dict]
"""``shard_fn(job, root, shard, counter) -> summary``: renders one shard (module level, so
that worker processes and Ray can pickle it)."""


def _init_worker(counter) -> None:
    global _COUNTER
    _COUNTER = counter


def _pool_task(shard_fn: ShardFn, job: Any, root: str, shard: int) -> dict:
    return shard_fn(job, root, shard, _COUNTER)


def _units(job: Any, shard: int) -> int:
    start, stop = job.shard_range(shard)
    return stop - start


def _run_local(shard_fn: ShardFn, job: Any, out: Path, todo: list[int], workers: int,
               tick: Callable[[int], None]) -> list[dict]:
    if workers == 1:
        results = []
        for shard in todo:
            results.append(shard_fn(job, out, shard, None))
            tick(_units(job, shard))
        return results
    ctx = mp.get_context("spawn")
    counter = ctx.Value("q", 0)
    results, seen = [], 0
    with ProcessPoolExecutor(workers, mp_context=ctx, initializer=_init_worker, initargs=(counter,)) as pool:
        pending = {pool.submit(_pool_task, shard_fn, job, str(out), s) for s in todo}
        while pending:
            finished, pending = wait(pending, timeout=0.25, return_when=FIRST_COMPLETED)
            results += [f.result() for f in finished]
            now = counter.value
            tick(now - seen)
            seen = now
    return results


def _run_ray(shard_fn: ShardFn, job: Any, out: Path, todo: list[int], address: str | None,
             tick: Callable[[int], None]) -> list[dict]:
    try:
        import ray
    except ImportError as exc:
        raise UserError("--backend ray needs Ray: pip install 'armstrike[ray]' (or use --backend local)") from exc
    ray.init(address=address, ignore_reinit_error=True, include_dashboard=False, log_to_driver=False)
    task = ray.remote(shard_fn)
    refs = {task.remote(job, str(out), s, None): s for s in todo}
    results = []
    while refs:
        ready, _ = ray.wait(list(refs), num_returns=1)
        for ref in ready:
            shard = refs.pop(ref)
            results.append(ray.get(ref))
            tick(_units(job, shard))
    return results


def run_shards(
    job: Any,
    out: Path,
    shard_fn: ShardFn,
    manifest_fn: Callable[[Any, list[dict] | None], dict[str, Any]],
    summarize_fn: Callable[[Path, int, Any], dict],
    total: int,
    workers: int = 2,
    backend: str = "local",
    ray_address: str | None = None,
    overwrite: bool = False,
    progress: Callable[[int, int], Any] | None = None,
) -> tuple[dict[str, Any], int, float, list[dict]]:
    """The manifest-and-shards machinery shared by frame and sequence datasets.

    Prepares ``out`` (refusing to mix configs unless ``overwrite``), writes the incomplete
    manifest, drops interrupted ``.partial`` shards, renders the missing shards with
    ``shard_fn`` on the backend, and rewrites the manifest with every shard's summary.

    Args:
        job: a frozen dataclass with ``n_shards``, ``shard_range(shard)`` and ``seed``;
            :func:`job_config` of it is the manifest's ``config``.
        out: the dataset folder.
        shard_fn: renders one shard, ``shard_fn(job, root, shard, counter)``; ``counter``
            (a shared ``multiprocessing.Value`` or None) counts the units it finishes.
        manifest_fn: ``manifest_fn(job, summaries or None)``: the manifest document.
        summarize_fn: ``summarize_fn(root, shard, job)``: a finished shard's summary.
        total: units (frames or episodes) in the whole dataset, for ``progress``.
        workers, backend, ray_address, overwrite, progress: as :func:`render_dataset`'s.

    Returns:
        The final manifest, the units rendered by this call, its seconds, and the summaries
        of the shards it rendered.
    """
    _prepare(out, job, overwrite)
    if not (out / MANIFEST).exists():
        write_json_atomic(out / MANIFEST, manifest_fn(job, None))
    done = _done_shards(out, job)
    todo = [i for i in range(job.n_shards) if i not in done]
    done_units = sum(_units(job, i) for i in done)
    state = {"done": done_units}

    def tick(n: int) -> None:
        state["done"] += n
        if progress is not None:
            progress(state["done"], total)

    tick(0)
    t0 = time.perf_counter()
    if backend == "local":
        fresh = _run_local(shard_fn, job, out, todo, workers, tick)
    elif backend == "ray":
        fresh = _run_ray(shard_fn, job, out, todo, ray_address, tick)
    else:
        raise UserError(f"unknown --backend {backend!r}: use local or ray")
    seconds = time.perf_counter() - t0
    summaries = [summarize_fn(out, i, job) for i in range(job.n_shards)]
    doc = manifest_fn(job, summaries)
    write_json_atomic(out / MANIFEST, doc)
    return doc, total - done_units, seconds, fresh


def render_dataset(
    job: RenderJob,
    out: Path,
    workers: int = 2,
    backend: str = "local",
    ray_address: str | None = None,
    overwrite: bool = False,
    progress: Callable[[int, int], Any] | None = None,
) -> RenderResult:
    """Render (or finish) the dataset ``job`` into ``out``.

    Args:
        job: what to render.
        out: the dataset folder.
        workers: local worker processes (``backend="local"``).
        backend: ``"local"`` or ``"ray"``.
        ray_address: Ray cluster address; None starts a local Ray.
        overwrite: replace a dataset made with another config.
        progress: called as ``progress(done_frames, total_frames)`` as frames finish.

    Returns:
        A :class:`RenderResult`. Raises :class:`UserError` for bad input.
    """
    doc, rendered, seconds, _ = run_shards(job, out, render_shard, _manifest, summarize_shard, job.frames,
                                        workers, backend, ray_address, overwrite, progress)
    return RenderResult(out, job.frames, rendered, seconds, doc["class_fraction"])


def iter_frames(root: Path) -> Iterable[dict]:
    """Every frame's metadata line of a finished dataset, in index order."""
    doc = read_json(root / MANIFEST, missing_hint=f"is {root} a dataset folder?")
    for shard in doc["shards"]:
        for line in (root / shard["meta"]).read_text().splitlines():
            yield json.loads(line)
