"""Run a policy for many seeded episodes in lock-step (batched ``predict``), and count successes.

Episode ``j`` of a condition gets the same seed whichever policy runs it, so
policies are compared on the same ball starts (paired evaluation).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np

from rl.env import BucketStrikeEnv
from rl.observation import with_perception
from rl.perception import PerceptionFilter, nominal_priors
from rl.vec import child_seeds
from vision.types import DetectorProtocol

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
    envs: list[BucketStrikeEnv],
    policy: Policy,
    n_episodes: int,
    seed: int,
    options: dict[str, Any] | None = None,
    progress: Any = None,
    detector: DetectorProtocol | None = None,
) -> list[EpisodeResult]:
    """Run ``n_episodes`` seeded episodes over the ``envs`` in lock-step.

    Args:
        envs: one or more envs of the same config; they take turns at episodes.
        policy: batched ``predict``; deterministic actions.
        n_episodes: episodes to run.
        seed: root seed; episode j resets with the j-th child of ``SeedSequence(seed)``.
        options: reset options for every episode (for example ``ball_y_range_m``).
        progress: optional tqdm-like object whose ``update(1)`` is called per episode.
        detector: for detector-mode envs with deferred detection (``detector=None``): one
            ``detect_batch`` per lock-step round over every env's frame.
    """
    seeds = child_seeds(seed, n_episodes)
    results: list[EpisodeResult] = []
    next_ep = 0
    active: dict[int, dict[str, Any]] = {}
    obs = np.zeros((len(envs),) + envs[0].observation_space.shape, dtype=np.float32)
    filters = [PerceptionFilter(*nominal_priors(e.scene)) for e in envs]
    # (env, frame, K, T_cam_world) to detect this round; the camera is the env's own (it is
    # jittered per episode with appearance="full")
    pending: list[tuple[int, np.ndarray, np.ndarray, np.ndarray]] = []

    def note(i: int, info: dict[str, Any]) -> None:
        """Count a miss now, or queue the frame for the batched detector."""
        if detector is None:
            active[i]["misses"] += int(not info["ball_found"])
        elif "rgb" in info:
            cam = envs[i].camera
            pending.append((i, info.pop("rgb"), info.pop("K", cam.K), info.pop("T_cam_world", cam.T_cam_world)))
        else:  # no detection this step (EnvConfig.detect_every): the last estimate stands
            last = filters[i].last
            obs[i] = with_perception(obs[i], last.ball_xyz_world, last.bucket_xyz_world)

    def perceive() -> None:
        if not pending:
            return
        frames, Ks, Ts = (np.stack([p[k] for p in pending]) for k in (1, 2, 3))
        dets = detector.detect_batch(frames, Ks, Ts)  # type: ignore[union-attr]
        for (i, *_), det in zip(pending, dets, strict=True):
            p = filters[i].update(det)
            obs[i] = with_perception(obs[i], p.ball_xyz_world, p.bucket_xyz_world)
            active[i]["misses"] += int(not p.ball_found)
        pending.clear()

    def start(i: int) -> None:
        nonlocal next_ep
        o, info = envs[i].reset(seed=seeds[next_ep], options=options)
        obs[i] = o
        filters[i].reset()
        active[i] = {"reward": 0.0, "misses": 0, "y": float(info["ball_start_xyz"][1])}
        note(i, info)
        next_ep += 1

    for i in range(min(len(envs), n_episodes)):
        start(i)
    perceive()
    while active:
        idx = sorted(active)
        actions, _ = policy.predict(obs[idx], deterministic=True)
        for i, a in zip(idx, np.asarray(actions), strict=True):
            o, r, term, trunc, info = envs[i].step(a)
            obs[i] = o
            ep = active[i]
            ep["reward"] += r
            if term or trunc:
                results.append(EpisodeResult(
                    success=bool(info["is_success"]), contact=bool(info["contact"]),
                    reward=float(ep["reward"]), steps=int(info["steps"]), ball_start_y_m=ep["y"],
                    ball_final_xyz=tuple(map(float, info["ball_final_xyz"])),  # type: ignore[arg-type]
                    detector_misses=ep["misses"] + int(detector is None and not info["ball_found"]),
                ))
                del active[i]
                if progress is not None:
                    progress.update(1)
                if next_ep < n_episodes:
                    start(i)
            else:
                note(i, info)
        perceive()
    return results
