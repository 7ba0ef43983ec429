"""Run a policy for many seeded episodes over a vector env (batched ``predict``), and count successes.

Episode ``j`` of a condition gets the ``j``-th child seed whichever policy runs it, so
policies are compared on the same starts (paired evaluation): env ``i`` of the vector
env plays episodes ``i, i + n, ...`` through its :class:`rl.vec.factory.EpisodeSchedule`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np
from stable_baselines3.common.vec_env import VecEnv

from rl.vec.factory import child_seeds

__all__ = ["EpisodeResult", "Policy", "run_episodes", "wilson_interval"]


class Policy(Protocol):
    """Anything with SB3's ``predict`` (a PPO model, the scripted striker)."""

    def predict(self, obs: np.ndarray, state: Any = None, episode_start: Any = None,
                deterministic: bool = True) -> tuple[np.ndarray, Any]:
        """Actions ``(N, 3)`` for observations ``(N, 18)``."""
        ...


@dataclass(frozen=True)
class EpisodeResult:
    """Outcome of one evaluation episode."""

    success: bool
    contact: bool
    reward: float
    steps: int
    ball_start_y_m: float
    ball_final_xyz: tuple[float, float, float]
    detector_misses: int
    fouled: bool = False
    """The arm touched what it must not (the table on the ``aim`` level)."""
    ball_start_xyz: tuple[float, float, float] | None = None
    bucket_xyz: tuple[float, float, float] | None = None
    """The bucket's centre at rim height."""

    def failure(self, half_width_m: float) -> str | None:
        """None for a success; else why it failed: ``"no contact"``, ``"fouled"``, or where the
        ball ended against the bucket (inner half width ``half_width_m``) along the line from
        the ball's start to the bucket: ``"short"``, ``"long"`` or ``"wide"``."""
        if self.success:
            return None
        if self.fouled:
            return "fouled"
        if not self.contact:
            return "no contact"
        if self.ball_start_xyz is None or self.bucket_xyz is None:
            return "missed"
        start, bucket, end = (np.asarray(v, float)[:2] for v in (self.ball_start_xyz, self.bucket_xyz,
                                                                   self.ball_final_xyz))
        line = (bucket - start) / max(float(np.linalg.norm(bucket - start)), 1e-9)
        along = float((end - bucket) @ line)
        across = float(abs((end - bucket) @ np.array([-line[1], line[0]])))
        if abs(along) <= half_width_m and across > half_width_m:
            return "wide"
        return "short" if along < 0 else "long"


def wilson_interval(successes: int, n: int, z: float = 1.959964) -> tuple[float, float]:
    """95% Wilson score interval (lower, upper) of a success rate; (0, 1) for n = 0."""
    if n == 0:
        return 0.0, 1.0
    p = successes / n
    denom = 1.0 + z * z / n
    centre = (p + z * z / (2 * n)) / denom
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / denom
    return max(0.0, centre - half), min(1.0, centre + half)


def run_episodes(
    venv: VecEnv,
    policy: Policy,
    n_episodes: int,
    seed: int,
    options: dict[str, Any] | None = None,
    progress: Any = None,
) -> list[EpisodeResult]:
    """Run ``n_episodes`` seeded episodes over the envs of ``venv``.

    Args:
        venv: from :func:`rl.vec.factory.make_vec_env` (its envs carry an ``EpisodeSchedule``); in
            detector mode it perceives every env's frame in one batch per step.
        policy: batched ``predict``; deterministic actions.
        n_episodes: episodes to run.
        seed: root seed; episode j resets with the j-th child of ``SeedSequence(seed)``.
        options: reset options for every episode (for example ``ball_y_range_m``).
        progress: optional tqdm-like object whose ``update(1)`` is called per episode.

    Returns:
        The results in episode order.
    """
    n = venv.num_envs
    seeds = child_seeds(seed, n_episodes)
    for i in range(n):
        venv.env_method("schedule", seeds[i::n], options, indices=[i])
    todo = [len(seeds[i::n]) for i in range(n)]
    results: dict[int, EpisodeResult] = {}
    obs = venv.reset()

    def start(i: int, info: dict[str, Any]) -> dict[str, Any]:
        return {"reward": 0.0, "misses": int(not info["ball_found"]), "y": float(info["ball_start_xyz"][1]),
                "episode": i + n * (len(seeds[i::n]) - todo[i])}

    eps = [start(i, venv.reset_infos[i]) for i in range(n)]
    while any(todo):
        actions, _ = policy.predict(obs, deterministic=True)
        obs, rewards, dones, infos = venv.step(np.asarray(actions))
        for i in range(n):
            if not todo[i]:
                continue
            ep, info = eps[i], infos[i]
            ep["reward"] += float(rewards[i])
            ep["misses"] += int(not info["ball_found"])
            if dones[i]:
                results[ep["episode"]] = EpisodeResult(
                    success=bool(info["is_success"]), contact=bool(info["contact"]), reward=ep["reward"],
                    steps=int(info["steps"]), ball_start_y_m=ep["y"],
                    ball_final_xyz=tuple(map(float, info["ball_final_xyz"])),  # type: ignore[arg-type]
                    detector_misses=ep["misses"], fouled=bool(info.get("fouled", False)),
                    ball_start_xyz=tuple(map(float, info["ball_start_xyz"])),  # type: ignore[arg-type]
                    bucket_xyz=tuple(map(float, info["bucket_xyz"])) if "bucket_xyz" in info else None)
                todo[i] -= 1
                if progress is not None:
                    progress.update(1)
                if todo[i]:
                    eps[i] = start(i, venv.reset_infos[i])
    return [results[j] for j in range(n_episodes)]
