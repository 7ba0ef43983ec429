"""Observation layouts: named slices of the observation vector, built and rewritten in one place.

Each task owns a layout (:attr:`rl.env.tasks.Task.layout`). The paper's (eq. 1), plus the
controller's lag, is :data:`PAPER_LAYOUT`: an ``(18,)`` float32 vector, world frame,
metres::

    ball          0:3    ball centre                    (x_b, y_b, z_b)
    tip           3:6    bat tip                        (x_4, y_4, z_4)
    bucket        6:9    bucket centre at rim height    (x_t, y_t, z_t)
    ball_to_tip   9:12   ball - tip                     (Dist_ball_arm as a vector)
    bucket_to_ball 12:15 bucket - ball                  (Dist_ball_box as a vector)
    lag           15:18  commanded tip target - tip     (known in both modes)

The ``aim`` level's :data:`AIM_LAYOUT` adds ``ball_velocity`` (18:21, m/s): zero while
the ball rests, the true velocity in oracle mode, and what a tracker estimates once one
is in the loop (the detector alone leaves it zero).
The ``obstacles`` level's :data:`OBSTACLE_LAYOUT` adds two posts (21:29: x, y, radius and
top z each, in the order of their x, zeros for an empty slot): the simulator's, which its task
writes, or those the detector read from the episode's first frame.

The perception part (ball and bucket, and the vectors that use them) is what a
perception source supplies; :meth:`ObservationLayout.with_estimate` rewrites just that.
"""

from __future__ import annotations

import numpy as np
from gymnasium import spaces

__all__ = ["AIM_LAYOUT", "OBSTACLE_LAYOUT", "OBS_BOUND", "PAPER_LAYOUT", "ObservationLayout"]

OBS_BOUND = 2.0
"""Every entry lies in [-OBS_BOUND, OBS_BOUND] metres (values are clipped to it)."""


class ObservationLayout:
    """Where each quantity sits in a task's observation vector (3 floats each, metres, world).

    Args:
        ball: the ball centre estimate.
        tip: the bat tip (FK of the measured joints).
        bucket: the bucket centre at rim height, estimate.
        ball_to_tip: ball - tip.
        bucket_to_ball: bucket - ball.
        lag: commanded tip target - tip (the controller's lag).
        ball_velocity: the ball's velocity, m/s (None: the layout has no such slot).
        obstacles: the obstacle posts, four floats each (x, y, radius, top z; zeros: no post in
            that slot), which the task writes (None: no such slots).
        size: length of the vector (a task may add slots of its own after these).
    """

    def __init__(self, ball: slice = slice(0, 3), tip: slice = slice(3, 6), bucket: slice = slice(6, 9),
                 ball_to_tip: slice = slice(9, 12), bucket_to_ball: slice = slice(12, 15),
                 lag: slice = slice(15, 18), ball_velocity: slice | None = None, obstacles: slice | None = None,
                 size: int = 18) -> None:
        self.ball, self.tip, self.bucket = ball, tip, bucket
        self.ball_to_tip, self.bucket_to_ball, self.lag, self.size = ball_to_tip, bucket_to_ball, lag, size
        self.ball_velocity, self.obstacles = ball_velocity, obstacles

    def posts(self, obs: np.ndarray) -> np.ndarray:
        """The obstacle posts ``(k, 4)`` (x, y, radius, top z) standing in ``obs`` (none: ``(0, 4)``)."""
        if self.obstacles is None:
            return np.zeros((0, 4))
        p = np.asarray(obs[self.obstacles], dtype=float).reshape(-1, 4)
        return p[p[:, 2] > 0]

    @property
    def post_slots(self) -> int:
        """How many obstacle posts the layout holds (0: no such slots)."""
        return 0 if self.obstacles is None else (self.obstacles.stop - self.obstacles.start) // 4

    def with_posts(self, obs: np.ndarray, posts: np.ndarray) -> np.ndarray:
        """``obs`` (in place) with the obstacle slots holding ``posts`` ``(k, 4)`` (x, y, radius,
        top z; at most as many as the slots), in the order of their x, zeros after them."""
        assert self.obstacles is not None, "this layout has no obstacle slots"
        p = np.asarray(posts, dtype=float).reshape(-1, 4)
        slots = np.zeros((self.post_slots, 4))
        if len(p) > len(slots):
            raise ValueError(f"{len(p)} posts for {len(slots)} obstacle slots")
        slots[:len(p)] = p[np.argsort(p[:, 0], kind="stable")]
        obs[self.obstacles] = np.clip(slots.ravel(), -OBS_BOUND, OBS_BOUND)
        return obs

    def space(self) -> spaces.Box:
        """The ``Box(-2, 2, (size,), float32)`` observation space."""
        return spaces.Box(-OBS_BOUND, OBS_BOUND, shape=(self.size,), dtype=np.float32)

    def build(self, ball_xyz: np.ndarray, tip_xyz: np.ndarray, bucket_xyz: np.ndarray,
              target_xyz: np.ndarray, ball_velocity_xyz: np.ndarray | None = None) -> np.ndarray:
        """The ``(size,)`` float32 observation from ``(3,)`` world positions, metres (and the
        ball's velocity, m/s, where the layout has its slot; None: zero)."""
        ball, tip, bucket = np.asarray(ball_xyz, float), np.asarray(tip_xyz, float), np.asarray(bucket_xyz, float)
        obs = np.zeros(self.size)
        obs[self.ball], obs[self.tip], obs[self.bucket] = ball, tip, bucket
        obs[self.ball_to_tip], obs[self.bucket_to_ball] = ball - tip, bucket - ball
        obs[self.lag] = np.asarray(target_xyz, float) - tip
        if self.ball_velocity is not None and ball_velocity_xyz is not None:
            obs[self.ball_velocity] = ball_velocity_xyz
        np.clip(obs, -OBS_BOUND, OBS_BOUND, out=obs)
        return obs.astype(np.float32)

    def with_estimate(self, obs: np.ndarray, ball_xyz: np.ndarray, bucket_xyz: np.ndarray,
                      ball_velocity_xyz: np.ndarray | None = None, tip_xyz: np.ndarray | None = None) -> np.ndarray:
        """A copy of ``obs`` with the ball and the bucket (and the vectors using them) replaced,
        and the ball's velocity where given and the layout has its slot; every other slot, a
        task's own ones included, is kept. ``tip_xyz``: the bat tip the vectors start from
        (float64, as :meth:`build` takes it: the same observation bit for bit); None: ``obs``'s
        float32 tip."""
        out = np.array(obs, dtype=np.float32)
        tip = obs[self.tip].astype(float) if tip_xyz is None else np.asarray(tip_xyz, float)
        ball, bucket = np.asarray(ball_xyz, float), np.asarray(bucket_xyz, float)
        for where, value in ((self.ball, ball), (self.bucket, bucket), (self.ball_to_tip, ball - tip),
                             (self.bucket_to_ball, bucket - ball)):
            out[where] = np.clip(value, -OBS_BOUND, OBS_BOUND)
        if self.ball_velocity is not None and ball_velocity_xyz is not None:
            out[self.ball_velocity] = np.clip(np.asarray(ball_velocity_xyz, float), -OBS_BOUND, OBS_BOUND)
        return out

    def read(self, obs: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """``(ball, tip, bucket, target)`` as float64 ``(3,)`` arrays from one observation."""
        ball, tip, bucket = (np.asarray(obs[s], dtype=float) for s in (self.ball, self.tip, self.bucket))
        return ball, tip, bucket, tip + np.asarray(obs[self.lag], dtype=float)


PAPER_LAYOUT = ObservationLayout()
"""The paper's eq. 1 layout plus the controller's lag: 18 floats."""
AIM_LAYOUT = ObservationLayout(ball_velocity=slice(18, 21), size=21)
"""The paper's layout plus the ball's velocity: 21 floats."""
OBSTACLE_LAYOUT = ObservationLayout(ball_velocity=slice(18, 21), obstacles=slice(21, 29), size=29)
"""``aim``'s layout plus two obstacle posts (x, y, radius, top z each): 29 floats."""
