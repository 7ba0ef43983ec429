"""A SubprocVecEnv whose processes each hold a chunk of envs (as a VecEnv) instead of one env.

Detector mode's cost per env step is a render (about 5 ms on one core) and a
detection (about 6 ms a frame on one core, batched). With one process per env and
the detector in the main process, the two phases take turns and the process
switches add about a millisecond an env. Here each of ``n_workers`` processes (one
per core) holds ``k`` envs in a :class:`~stable_baselines3.common.vec_env.DummyVecEnv`
wrapped in :class:`rl.perception.wrappers.PerceptionVecEnv` with its own one-thread detector: every
core renders its chunk and then detects it in one batch, and the main process only
runs the policy (``rl benchmark --vec pool`` against ``--vec subproc`` measures the gain).

:class:`ChunkedSubprocVecEnv` is an SB3 ``VecEnv`` whose env ``i`` is env ``i - offset``
of the worker that holds it; seeds, options, ``reset_infos`` and the attribute and
method calls are routed accordingly, through SB3's public VecEnv API only.
"""

from __future__ import annotations

import multiprocessing as mp
import pickle
import signal
import traceback
from collections.abc import Callable, Sequence
from typing import Any

import gymnasium as gym
import numpy as np
from stable_baselines3.common.vec_env import VecEnv
from stable_baselines3.common.vec_env.base_vec_env import CloudpickleWrapper, VecEnvIndices

__all__ = ["ChunkedSubprocVecEnv", "chunk_sizes"]


def chunk_sizes(n_envs: int, n_workers: int) -> list[int]:
    """Split ``n_envs`` into ``min(n_workers, n_envs)`` contiguous chunks, sizes differing by at most 1."""
    w = max(1, min(n_workers, n_envs))
    return [n_envs // w + (1 if i < n_envs % w else 0) for i in range(w)]


def _send(remote: Any, message: Any) -> None:
    """Send to a worker; a dead one is reported by the reply that then never comes (:func:`_gather`)."""
    try:
        remote.send(message)
    except OSError:
        pass


def _drain(remotes: Sequence[Any]) -> None:
    """Read (and drop) one reply from each live pipe."""
    for remote in remotes:
        try:
            remote.recv()
        except Exception:  # noqa: BLE001 - closing: a dead worker or an odd reply changes nothing
            pass


def _worker(remote: Any, parent_remote: Any, build: CloudpickleWrapper) -> None:
    parent_remote.close()
    import torch

    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C stops the main process, which closes us

    torch.set_num_threads(1)
    venv: VecEnv | None = None
    failed: _WorkerError | None = None
    try:
        venv = build.var()
    except Exception as exc:  # noqa: BLE001 - every command then answers with it
        failed = _WorkerError(f"building the envs: {type(exc).__name__}: {exc}", exc)
    try:
        while True:
            try:
                cmd, data = remote.recv()
            except (EOFError, ConnectionError, KeyboardInterrupt):  # the main process ended (a kill too)
                break
            if venv is None:
                reply: Any = None if cmd == "close" else failed
            else:
                try:
                    reply = _serve(venv, cmd, data)
                except Exception as exc:  # noqa: BLE001 - sent to the main process, raised there
                    reply = _WorkerError(f"{type(exc).__name__}: {exc}", exc)
            try:
                remote.send(reply)
            except ConnectionError:  # the main process ended while this one worked
                break
            if cmd == "close":
                break
    finally:
        if venv is not None:
            venv.close()
        remote.close()


class _WorkerError:
    """An exception raised in a worker, carried to the main process with its traceback."""

    def __init__(self, message: str, exc: BaseException) -> None:
        self.message = message
        self.traceback = "".join(traceback.format_exception(exc))
        try:  # keep the original type where it survives the trip (a UserError stays one)
            pickle.loads(pickle.dumps(exc))
            self.exc: BaseException | None = exc
        except Exception:  # noqa: BLE001
            self.exc = None


def _gather(remotes: Sequence[Any]) -> list[Any]:
    """One reply from each of ``remotes``, all read (so no stale reply is left in a pipe) even
    when one fails; then raises the first worker's exception, if any."""
    replies: list[Any] = []
    for remote in remotes:
        try:
            replies.append(remote.recv())
        except (EOFError, OSError) as exc:  # the worker is gone
            replies.append(_WorkerError(f"the worker process ended ({type(exc).__name__})", exc))
        except Exception as exc:  # noqa: BLE001 - a reply that does not unpickle
            replies.append(_WorkerError(f"unreadable reply: {type(exc).__name__}: {exc}", exc))
    for reply in replies:
        if isinstance(reply, _WorkerError):
            if reply.exc is not None and not isinstance(reply.exc, (EOFError, OSError)):
                reply.exc.add_note(f"raised in a ChunkedSubprocVecEnv worker:\n{reply.traceback}")
                raise reply.exc
            raise RuntimeError(f"a ChunkedSubprocVecEnv worker failed: {reply.message}")
    return replies


def _serve(venv: VecEnv, cmd: str, data: Any) -> Any:
    if cmd == "step":
        obs, rews, dones, infos = venv.step(data)
        return obs, rews, dones, infos, list(venv.reset_infos)
    if cmd == "reset":
        obs = venv.reset()
        return obs, list(venv.reset_infos)
    if cmd == "seed":
        return venv.seed(data)
    if cmd == "set_options":
        return venv.set_options(data)  # type: ignore[func-returns-value]
    if cmd == "spaces":
        return venv.observation_space, venv.action_space, venv.num_envs
    if cmd == "get_attr":
        return venv.get_attr(data[0], data[1])
    if cmd == "has_attr":
        return venv.has_attr(data)
    if cmd == "set_attr":
        return venv.set_attr(data[0], data[1], data[2])  # type: ignore[func-returns-value]
    if cmd == "env_method":
        return venv.env_method(data[0], *data[1], indices=data[2], **data[3])
    if cmd == "is_wrapped":
        return venv.env_is_wrapped(data[0], data[1])
    if cmd == "images":
        return list(venv.get_images())
    if cmd == "close":
        return None
    raise NotImplementedError(f"{cmd!r} is not a ChunkedSubprocVecEnv command")


class ChunkedSubprocVecEnv(VecEnv):
    """Run each of ``builders`` (a function returning a VecEnv of some envs) in its own process.

    Args:
        builders: picklable (cloudpickle) functions, one per worker; each returns a VecEnv
            whose innermost env is a ``DummyVecEnv``. The envs are numbered in order.
        start_method: multiprocessing start method (``forkserver``: safe with torch threads).
    """

    def __init__(self, builders: Sequence[Callable[[], VecEnv]], start_method: str = "forkserver") -> None:
        ctx = mp.get_context(start_method)
        self.waiting, self.closed = False, False
        self.remotes: list[Any] = []
        self.processes: list[Any] = []
        try:
            for build in builders:
                remote, work_remote = ctx.Pipe()
                self.remotes.append(remote)
                proc = ctx.Process(target=_worker, args=(work_remote, remote, CloudpickleWrapper(build)),
                                   daemon=True)
                proc.start()
                self.processes.append(proc)
                work_remote.close()
            for remote in self.remotes:
                _send(remote, ("spaces", None))
            specs = _gather(self.remotes)
            self.sizes = [int(s[2]) for s in specs]
            self.offsets = np.concatenate([[0], np.cumsum(self.sizes)]).astype(int)
            super().__init__(int(self.offsets[-1]), specs[0][0], specs[0][1])
        except BaseException:
            self._shut_down(polite=False)
            raise

    def _chunks(self, values: Sequence[Any]) -> list[list[Any]]:
        return [list(values[self.offsets[w]:self.offsets[w + 1]]) for w in range(len(self.remotes))]

    def _by_worker(self, indices: VecEnvIndices) -> tuple[dict[int, list[int]], list[tuple[int, int]]]:
        """Env indices (negative ones count from the end, as in SB3) -> {worker: its local
        indices}, and for each asked index its (worker, position in that worker's list)."""
        targets: dict[int, list[int]] = {}
        where: list[tuple[int, int]] = []
        asked = range(self.num_envs) if indices is None else [indices] if isinstance(indices, int) else indices
        for i in asked:
            i = int(i) % self.num_envs
            w = int(np.searchsorted(self.offsets, i, side="right")) - 1
            local = targets.setdefault(w, [])
            where.append((w, len(local)))
            local.append(i - int(self.offsets[w]))
        return targets, where

    def _call(self, cmd: str, indices: VecEnvIndices, make: Callable[[list[int]], Any]) -> list[Any]:
        """Send ``cmd`` to the workers that hold ``indices``; the answers in the order asked."""
        targets, where = self._by_worker(indices)
        for w, local in targets.items():
            _send(self.remotes[w], (cmd, make(local)))
        replies = dict(zip(targets, _gather([self.remotes[w] for w in targets]), strict=True))
        return [replies[w][k] for w, k in where]

    def step_async(self, actions: np.ndarray) -> None:
        for remote, chunk in zip(self.remotes, self._chunks(actions), strict=True):
            _send(remote, ("step", np.asarray(chunk)))
        self.waiting = True

    def step_wait(self) -> Any:
        self.waiting = False
        results = _gather(self.remotes)
        obs = np.concatenate([r[0] for r in results])
        rews = np.concatenate([r[1] for r in results])
        dones = np.concatenate([r[2] for r in results])
        infos = [info for r in results for info in r[3]]
        self.reset_infos = [info for r in results for info in r[4]]
        return obs, rews, dones, infos

    def seed(self, seed: int | None = None) -> Sequence[int | None]:
        """Seed the next reset as SB3 does: env ``i`` gets ``seed + i`` (each worker its range)."""
        if seed is None:
            seed = int(np.random.randint(0, np.iinfo(np.uint32).max, dtype=np.uint32))
        for w, remote in enumerate(self.remotes):
            _send(remote, ("seed", seed + int(self.offsets[w])))
        _gather(self.remotes)
        return [seed + i for i in range(self.num_envs)]

    def set_options(self, options: list[dict] | dict | None = None) -> None:
        """Reset options of the next reset: one dict for all envs, or one per env."""
        chunks = ([options] * len(self.remotes) if not isinstance(options, list)
                  else self._chunks(options))
        for remote, chunk in zip(self.remotes, chunks, strict=True):
            _send(remote, ("set_options", chunk))
        _gather(self.remotes)

    def reset(self) -> np.ndarray:
        for remote in self.remotes:
            _send(remote, ("reset", None))
        results = _gather(self.remotes)
        self.reset_infos = [info for r in results for info in r[1]]
        return np.concatenate([r[0] for r in results])

    def close(self) -> None:
        if self.closed:
            return
        self._shut_down(polite=True)
        self.closed = True

    def _shut_down(self, polite: bool, timeout_s: float = 30.0) -> None:
        """Stop the workers: ask each to close (``polite``), wait, terminate the ones left, and
        close every pipe; a worker that already died is no obstacle."""
        if polite:
            if self.waiting:
                _drain(self.remotes)
                self.waiting = False
            for remote in self.remotes:
                try:
                    remote.send(("close", None))
                except OSError:
                    pass
            _drain(self.remotes)
        for proc in self.processes:
            proc.join(timeout_s if polite else 0.1)
            if proc.is_alive():
                proc.terminate()
                proc.join(5.0)
        for remote in self.remotes:
            remote.close()

    def get_images(self) -> Sequence[np.ndarray | None]:
        for remote in self.remotes:
            _send(remote, ("images", None))
        return [img for reply in _gather(self.remotes) for img in reply]

    def has_attr(self, attr_name: str) -> bool:
        for remote in self.remotes:
            _send(remote, ("has_attr", attr_name))
        return all(_gather(self.remotes))

    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        return self._call("get_attr", indices, lambda local: (attr_name, local))

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        targets, _ = self._by_worker(indices)
        for w, local in targets.items():
            _send(self.remotes[w], ("set_attr", (attr_name, value, local)))
        _gather([self.remotes[w] for w in targets])

    def env_method(self, method_name: str, *method_args: Any, indices: VecEnvIndices = None,
                   **method_kwargs: Any) -> list[Any]:
        return self._call("env_method", indices, lambda local: (method_name, method_args, local, method_kwargs))

    def env_is_wrapped(self, wrapper_class: type[gym.Wrapper], indices: VecEnvIndices = None) -> list[bool]:
        return self._call("is_wrapped", indices, lambda local: (wrapper_class, local))
