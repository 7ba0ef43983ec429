"""Worker processes that each step a chunk of envs and detect their frames in one batch.

Detector mode's cost per env step is a render (about 5 ms on one core) and a
detection (about 6 ms a frame on one core, batched). With one process per env and
the detector in the main process, the two phases take turns and the process
switches add about a millisecond an env. Here each of ``n_workers`` processes (one
per core) holds ``k`` envs in a :class:`~stable_baselines3.common.vec_env.DummyVecEnv`
wrapped in :class:`rl.vec_detect.BatchedDetectionVecEnv` with its own one-thread
detector: every core renders its chunk and then detects it in one batch, and the
main process only runs the policy.

:class:`WorkerVecEnv` is an SB3 ``VecEnv`` whose env ``i`` is env ``i - offset`` of
the worker that holds it; seeds, options, ``reset_infos`` and the attribute and
method calls are routed accordingly.
"""

from __future__ import annotations

import multiprocessing as mp
from collections.abc import Callable, Sequence
from typing import Any

import gymnasium as gym
import numpy as np
from stable_baselines3.common.vec_env import DummyVecEnv, VecEnv
from stable_baselines3.common.vec_env.base_vec_env import CloudpickleWrapper, VecEnvIndices

__all__ = ["WorkerVecEnv", "chunk_sizes"]


def chunk_sizes(n_envs: int, n_workers: int) -> list[int]:
    """Split ``n_envs`` into ``min(n_workers, n_envs)`` contiguous chunks, sizes differing by at most 1."""
    w = max(1, min(n_workers, n_envs))
    return [n_envs // w + (1 if i < n_envs % w else 0) for i in range(w)]


def _innermost(venv: VecEnv) -> DummyVecEnv:
    while not isinstance(venv, DummyVecEnv):
        venv = venv.venv  # type: ignore[attr-defined]
    return venv


def _worker(remote: Any, parent_remote: Any, build: CloudpickleWrapper) -> None:
    parent_remote.close()
    import torch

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
            except (EOFError, KeyboardInterrupt):
                break
            if venv is None:
                remote.send(None if cmd == "close" else failed)
            else:
                try:
                    reply = _serve(venv, _innermost(venv), cmd, data)
                except Exception as exc:  # noqa: BLE001 - sent to the main process, raised there
                    reply = _WorkerError(f"{type(exc).__name__}: {exc}", exc)
                remote.send(reply)
            if cmd == "close":
                break
    finally:
        if venv is not None:
            venv.close()
        remote.close()


class _WorkerError:
    """An exception raised in a worker, carried to the main process."""

    def __init__(self, message: str, exc: BaseException) -> None:
        self.message = message
        try:  # keep the original type where it pickles
            import pickle

            pickle.dumps(exc)
            self.exc: BaseException | None = exc
        except Exception:  # noqa: BLE001
            self.exc = None


def _gather(remotes: Sequence[Any]) -> list[Any]:
    """One reply from each of ``remotes`` (all read, so none is left in a pipe); raises the
    first worker's exception, if any."""
    replies = [remote.recv() for remote in remotes]
    for reply in replies:
        if isinstance(reply, _WorkerError):
            if reply.exc is not None:  # the worker's own exception (a UserError stays one)
                raise reply.exc
            raise RuntimeError(f"a WorkerVecEnv worker failed: {reply.message}")
    return replies


def _serve(venv: VecEnv, inner: DummyVecEnv, cmd: str, data: Any) -> Any:
    if cmd == "step":
        obs, rews, dones, infos = venv.step(data)
        return obs, rews, dones, infos, list(inner.reset_infos)
    if cmd == "reset":
        inner._seeds, inner._options = list(data[0]), list(data[1])
        obs = venv.reset()
        return obs, list(inner.reset_infos)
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
    if cmd == "close":
        return None
    raise NotImplementedError(f"{cmd!r} is not a WorkerVecEnv command")


class WorkerVecEnv(VecEnv):
    """Run each of ``builders`` (a function returning a VecEnv of some envs) in its own process.

    Args:
        builders: picklable (cloudpickle) functions, one per worker; each returns a VecEnv
            whose innermost env is a ``DummyVecEnv``. The envs are numbered in order.
        start_method: multiprocessing start method (``forkserver``: safe with torch threads).
    """

    def __init__(self, builders: Sequence[Callable[[], VecEnv]], start_method: str = "forkserver") -> None:
        ctx = mp.get_context(start_method)
        self.waiting, self.closed = False, False
        pipes = [ctx.Pipe() for _ in builders]
        self.remotes = [p[0] for p in pipes]
        self.processes = []
        for (remote, work_remote), build in zip(pipes, builders, strict=True):
            proc = ctx.Process(target=_worker, args=(work_remote, remote, CloudpickleWrapper(build)), daemon=True)
            proc.start()
            self.processes.append(proc)
            work_remote.close()
        try:
            for remote in self.remotes:
                remote.send(("spaces", None))
            specs = _gather(self.remotes)
        except BaseException:
            for proc in self.processes:
                proc.terminate()
            for remote in self.remotes:
                remote.close()
            raise
        self.sizes = [int(s[2]) for s in specs]
        self.offsets = np.concatenate([[0], np.cumsum(self.sizes)]).astype(int)
        super().__init__(int(self.offsets[-1]), specs[0][0], specs[0][1])

    def _chunks(self, values: Sequence[Any]) -> list[list[Any]]:
        return [list(values[self.offsets[w]:self.offsets[w + 1]]) for w in range(len(self.remotes))]

    def _by_worker(self, indices: VecEnvIndices) -> dict[int, list[int]]:
        """Global env indices -> {worker: local indices}, in order."""
        out: dict[int, list[int]] = {}
        for i in self._get_indices(indices):
            w = int(np.searchsorted(self.offsets, i, side="right")) - 1
            out.setdefault(w, []).append(int(i - self.offsets[w]))
        return out

    def _call(self, cmd: str, indices: VecEnvIndices, make: Callable[[list[int]], Any]) -> list[Any]:
        targets = self._by_worker(indices)
        for w, local in targets.items():
            self.remotes[w].send((cmd, make(local)))
        return [x for reply in _gather([self.remotes[w] for w in targets]) for x in reply]

    def step_async(self, actions: np.ndarray) -> None:
        for remote, chunk in zip(self.remotes, self._chunks(actions), strict=True):
            remote.send(("step", np.asarray(chunk)))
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

    def reset(self) -> np.ndarray:
        for remote, seeds, options in zip(self.remotes, self._chunks(self._seeds), self._chunks(self._options),
                                          strict=True):
            remote.send(("reset", (seeds, options)))
        results = _gather(self.remotes)
        self.reset_infos = [info for r in results for info in r[1]]
        self._reset_seeds()
        self._reset_options()
        return np.concatenate([r[0] for r in results])

    def close(self) -> None:
        if self.closed:
            return
        if self.waiting:
            for remote in self.remotes:
                remote.recv()
        for remote in self.remotes:
            remote.send(("close", None))
        for remote in self.remotes:
            try:
                remote.recv()
            except EOFError:
                pass
        for proc in self.processes:
            proc.join()
        for remote in self.remotes:
            remote.close()
        self.closed = True

    def has_attr(self, attr_name: str) -> bool:
        for remote in self.remotes:
            remote.send(("has_attr", attr_name))
        return all(_gather(self.remotes))

    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        return self._call("get_attr", indices, lambda local: (attr_name, local))

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        targets = self._by_worker(indices)
        for w, local in targets.items():
            self.remotes[w].send(("set_attr", (attr_name, value, local)))
        _gather([self.remotes[w] for w in targets])

    def env_method(self, method_name: str, *method_args: Any, indices: VecEnvIndices = None,
                   **method_kwargs: Any) -> list[Any]:
        return self._call("env_method", indices, lambda local: (method_name, method_args, local, method_kwargs))

    def env_is_wrapped(self, wrapper_class: type[gym.Wrapper], indices: VecEnvIndices = None) -> list[bool]:
        return self._call("is_wrapped", indices, lambda local: (wrapper_class, local))
