"""Injected estimate error: a per-episode bias and per-observation noise on the ball's and the
bucket's estimates (:class:`~rl.perception.config.EstimateNoise`), each episode's stream drawn
from its env's generator at the reset (:func:`episode_seed`)."""

from __future__ import annotations

import numpy as np

from rl.perception.config import EstimateNoise

__all__ = ["EstimateNoiser", "episode_seed"]


def episode_seed(env_rng: np.random.Generator) -> int:
    """An episode's estimate-noise seed: one draw from the env's generator at its reset."""
    return int(env_rng.integers(2**63))


class EstimateNoiser:
    """One env's injected estimate error: a per-episode bias and per-observation noise in the
    table plane (:class:`~rl.perception.config.EstimateNoise`), of fixed length and Gaussian, or with
    lengths drawn from the model's quantiles.

    Its generator comes from the env's at each reset (one draw, only when the noise is
    active), so the episodes' other draws are as without it.
    """

    def __init__(self, noise: EstimateNoise) -> None:
        self.noise = noise
        self._rng: np.random.Generator | None = None
        self._bias = np.zeros((2, 3))

    def reset(self, env_rng: np.random.Generator) -> None:
        """A new episode: its own stream from the env's generator, and this episode's bias."""
        self.start(episode_seed(env_rng))

    def start(self, seed: int) -> None:
        """A new episode: its own stream from ``seed`` (:func:`episode_seed`), and this episode's bias."""
        n = self.noise
        self._rng = np.random.default_rng(seed)
        angles = self._rng.uniform(0.0, 2.0 * np.pi, 2)
        self._bias = np.stack([np.cos(angles), np.sin(angles), np.zeros(2)], axis=1)
        lengths = [self._length(q) if q else fixed for q, fixed in
                   ((n.ball_bias_quantiles_m, n.ball_bias_m), (n.bucket_bias_quantiles_m, n.bucket_bias_m))]
        self._bias *= np.array(lengths)[:, None]

    def _length(self, quantiles: tuple[float, ...]) -> float:
        """One draw from the inverse CDF given by evenly spaced ``quantiles``."""
        assert self._rng is not None
        return float(np.interp(self._rng.uniform(), np.linspace(0.0, 1.0, len(quantiles)), quantiles))

    def _jitter(self, quantiles: tuple[float, ...], sigma: float) -> np.ndarray:
        """This observation's error on one object, ``(3,)``: a quantile-drawn length in a random
        direction, or Gaussian ``sigma`` on each horizontal axis."""
        assert self._rng is not None
        if not quantiles:
            return np.array([*(self._rng.normal(size=2) * sigma), 0.0])
        angle = self._rng.uniform(0.0, 2.0 * np.pi)
        return self._length(quantiles) * np.array([np.cos(angle), np.sin(angle), 0.0])

    def __call__(self, ball: np.ndarray, bucket: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The estimates (``(3,)`` metres) plus this episode's bias and this observation's noise."""
        n = self.noise
        assert self._rng is not None, "reset() first"
        if not (n.ball_jitter_quantiles_m or n.bucket_jitter_quantiles_m):  # the Gaussian model's own draws
            sigma = np.array([[n.ball_sigma_m] * 2 + [0.0], [n.bucket_sigma_m] * 2 + [0.0]])
            jitter = self._rng.normal(size=(2, 3)) * sigma
        else:
            jitter = np.stack([self._jitter(n.ball_jitter_quantiles_m, n.ball_sigma_m),
                               self._jitter(n.bucket_jitter_quantiles_m, n.bucket_sigma_m)])
        return ball + self._bias[0] + jitter[0], bucket + self._bias[1] + jitter[1]
