"""The BucketStrike gymnasium environment (paper sections 2.2-2.4 and 3).

One episode: the bat tip starts at (0.42, -0.08, 0.22), the ball at
(0.8, U(-y, y), 0). Each step moves the commanded tip by at most n per axis
(eq. 4), the closed-form IK with phi fixed turns it into joint targets. At the
first bat-ball contact the arm stops and the ball's roll-out is simulated to its
end; the episode then terminates with the phase 2 reward (section 2.4).
"""

from __future__ import annotations

import logging
from dataclasses import replace
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from kinematics import CameraConfig, forward, inverse
from rl.appearance import randomize_appearance
from rl.config import EnvConfig
from rl.observation import build_observation, observation_space
from rl.perception import Perception, PerceptionFilter, load_detector
from rl.rewards import phase1_reward, phase2_reward
from sim import LightConfig, SceneConfig, World, render
from sim.randomization import (
    RandomizationConfig,
    sample_camera,
    sample_distractors,
    sample_light,
    sample_looks,
)
from sim.stager import SceneStager
from vision.types import DetectorProtocol

__all__ = ["BucketStrikeEnv"]

log = logging.getLogger(__name__)


class BucketStrikeEnv(gym.Env):
    """Strike the ball once so that it rolls off the table edge into the bucket.

    Args:
        config: the task (source, action scale, workspace, reward, roll-out).
        scene: the simulated world; defaults to :class:`sim.SceneConfig`.
        detector: detector mode only. A :class:`~vision.types.DetectorProtocol`, a
            checkpoint path or ``"colour"`` (see :func:`rl.perception.load_detector`);
            None defers detection: the observation's ball and bucket are left at the
            last estimate and ``info["rgb"]`` carries the frame, for
            :class:`rl.vec_detect.BatchedDetectionVecEnv` to detect in one batch.
        record: keep the tip and ball trajectories (``self.trace``) for plots.
        record_frames: also keep top-down frames (``self.trace["frames"]``) for a video.
        render_mode: ``"rgb_array"`` makes :meth:`render` return the top-down frame.

    Observation: see :mod:`rl.observation` (``(18,)`` float32, metres). The reward and
    ``is_success`` always use the simulator's state (privileged, as in the paper's
    training); only the observation depends on the source.
    Action: ``(3,)`` in [-1, 1], the tip displacement over ``action_scale_m``.

    ``info`` keys: ``is_success``, ``contact``, ``ik_clamped``, ``ball_found``,
    ``bucket_found`` (of the latest detection; always True in oracle mode), ``detected``
    (a detection ran for this observation), ``ball_final_xyz`` (after the roll-out, else the ball now),
    ``ball_start_xyz``, ``steps``.

    Reset options (``env.reset(options={...})``): ``ball_y_range_m`` (y of the
    ball's start in U(-y, y)), ``ball_y_m`` (an exact start y), ``bucket_jitter_m``.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 15}

    def __init__(
        self,
        config: EnvConfig | None = None,
        scene: SceneConfig | None = None,
        detector: DetectorProtocol | str | None = None,
        record: bool = False,
        record_frames: bool = False,
        render_mode: str | None = None,
        **overrides: Any,
    ) -> None:
        super().__init__()
        cfg = config if config is not None else EnvConfig()
        self.config = replace(cfg, **overrides) if overrides else cfg
        self.scene = scene if scene is not None else SceneConfig()
        self.render_mode = render_mode
        self.record, self.record_frames = record or record_frames, record_frames
        self.observation_space = observation_space()
        self.action_space = spaces.Box(-1.0, 1.0, shape=(3,), dtype=np.float32)

        self.world = World(self.scene)
        self._base_camera = replace(self.scene.camera, width=self.config.image_size_px,
                                    height=self.config.image_size_px)
        self._camera = self._base_camera
        self._light = LightConfig()
        self._randomization = RandomizationConfig()
        self._stager: SceneStager | None = None
        if self.config.source == "detector" and self.config.randomize and self.config.appearance == "full":
            # Visual-only extras (floor, distractors, textures), made before the state snapshot.
            self._stager = SceneStager(self.world, None,
                                       distractor_slots=max(self._randomization.max_distractors, 1))
        k = self.scene.bucket
        self._bucket_nominal_xyz = np.array([k.centre_xyz[0], k.centre_xyz[1], k.rim_z])
        self._ball_nominal_xyz = np.asarray(self.scene.ball_start_xyz, dtype=float)
        self._q_start = inverse(np.asarray(self.scene.start_tip_xyz), self.config.phi_rad,
                                self.scene.arm).q_rad
        self._initial_state = self.world.save_state()
        self._ws_min = np.asarray(self.config.workspace_min_xyz, dtype=float)
        self._ws_max = np.asarray(self.config.workspace_max_xyz, dtype=float)

        self.detector: DetectorProtocol | None = None
        self.defer_detection = False
        if self.config.source == "detector":
            if detector is None:
                self.defer_detection = True
            elif isinstance(detector, str):
                self.detector = load_detector(detector, self._camera.K, self._camera.T_cam_world,
                                              self._ball_nominal_xyz[2], k.rim_z)
            else:
                self.detector = detector
        self.perception = PerceptionFilter(self._ball_nominal_xyz, self._bucket_nominal_xyz)
        self._reset_episode_state()

    # ------------------------------------------------------------------ helpers
    def _reset_episode_state(self) -> None:
        self.steps = 0
        self.contact = False
        self.done = False
        self.target_xyz = np.asarray(self.scene.start_tip_xyz, dtype=float).copy()
        self.ball_start_xyz = self._ball_nominal_xyz.copy()
        self.bucket_xyz = self._bucket_nominal_xyz.copy()
        self.ball_final_xyz: np.ndarray | None = None
        self.success = False
        self._last = Perception(self._ball_nominal_xyz, self._bucket_nominal_xyz, True, True)
        self.trace: dict[str, list[Any]] = {"tip_xyz": [], "ball_xyz": [], "frames": [], "detections": []}

    @property
    def camera(self) -> CameraConfig:
        """The top-down camera of this episode's frames (``K``, ``T_cam_world``; jittered
        per episode with ``appearance="full"``)."""
        return self._camera

    def _tip_xyz(self) -> np.ndarray:
        if self.config.source == "detector":
            return forward(self.world.joint_angles(), self.scene.arm).tip_xyz
        return self.world.tip_xyz()

    def _render_frame(self) -> np.ndarray:
        return render(self.world, self._camera, self._light).rgb

    def _observe(self) -> tuple[np.ndarray, dict[str, Any]]:
        """Observation and the perception part of ``info`` for the current state."""
        tip = self._tip_xyz()
        extra: dict[str, Any] = {"detected": self.config.source == "detector"}
        look = self.steps % max(self.config.detect_every, 1) == 0
        if self.config.source == "detector" and not look:
            extra["detected"] = False
            if self.record_frames:
                self.trace["frames"].append(self._render_frame())
            if self.record:
                self.trace["detections"].append(None)
        elif self.config.source == "oracle":
            self._last = Perception(self.world.position("ball"), self.bucket_xyz.copy(), True, True)
            if self.record_frames:
                self.trace["frames"].append(self._render_frame())
            if self.record:
                self.trace["detections"].append(None)
        else:
            rgb = self._render_frame()
            if self.defer_detection:
                extra["rgb"] = rgb
                extra["K"], extra["T_cam_world"] = self._camera.K, self._camera.T_cam_world
            else:
                assert self.detector is not None
                det = self.detector.detect(rgb, self._camera.K, self._camera.T_cam_world)
                self._last = self.perception.update(det)
            if self.record:
                self.trace["detections"].append(None if self.defer_detection else det)
            if self.record_frames:
                self.trace["frames"].append(rgb)
        if self.record:
            self.trace["tip_xyz"].append(tip.copy())
            self.trace["ball_xyz"].append(self.world.position("ball"))
        obs = build_observation(self._last.ball_xyz_world, tip, self._last.bucket_xyz_world,
                                self.target_xyz)
        extra["ball_found"] = self._last.ball_found
        extra["bucket_found"] = self._last.bucket_found
        return obs, extra

    def _info(self, ik_clamped: bool) -> dict[str, Any]:
        final = self.ball_final_xyz if self.ball_final_xyz is not None else self.world.position("ball")
        return {
            "is_success": bool(self.success),
            "contact": bool(self.contact),
            "ik_clamped": bool(ik_clamped),
            "ball_final_xyz": np.asarray(final, dtype=float).copy(),
            "ball_start_xyz": self.ball_start_xyz.copy(),
            "steps": self.steps,
        }

    def _in_bucket_xy(self, p: np.ndarray, margin: float = 0.0) -> bool:
        half = self.scene.bucket.inner_half_extent - margin
        return bool(abs(p[0] - self.bucket_xyz[0]) < half and abs(p[1] - self.bucket_xyz[1]) < half)

    def _rollout(self) -> None:
        """Phase 2: the arm holds still; simulate the ball until it rests, falls past or is caught."""
        ro, k, w = self.config.rollout, self.scene.bucket, self.world
        radius = self.scene.ball.radius
        on_table_z = self.scene.table.top_z + radius - 1e-3
        fallen_z = k.floor_top_z - ro.fallen_margin_m
        n_checks = int(np.ceil(ro.max_time_s / self.scene.physics.time_step / ro.check_every))
        frame_every = max(1, round(4 / ro.check_every))
        p = w.position("ball")
        for i in range(n_checks):
            w.step(ro.check_every)
            p = w.position("ball")
            if self.record and i % frame_every == 0:
                self.trace["tip_xyz"].append(self._tip_xyz())
                self.trace["ball_xyz"].append(p)
                det = None
                if self.record_frames:
                    rgb = self._render_frame()
                    self.trace["frames"].append(rgb)
                    if self.detector is not None:
                        det = self.detector.detect(rgb, self._camera.K, self._camera.T_cam_world)
                self.trace["detections"].append(det)
            inside = self._in_bucket_xy(p)
            if inside and p[2] < k.rim_z - radius:
                if not ro.settle_in_bucket or float(np.linalg.norm(w.velocity("ball"))) < 0.02:
                    break
            if p[2] < fallen_z:
                break
            if p[2] > on_table_z and float(np.linalg.norm(w.velocity("ball"))) < ro.rest_speed_mps:
                break
        self.ball_final_xyz = p
        self.success = self._in_bucket_xy(p) and p[2] < k.rim_z

    # ------------------------------------------------------------------ gym API
    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """Start an episode; see the class docstring for ``options``."""
        super().reset(seed=seed)
        opts = options or {}
        rng = self.np_random
        self.world.restore_state(self._initial_state)
        self._reset_episode_state()
        self.world.reset_arm(self._q_start)

        y_range = float(opts.get("ball_y_range_m", self.config.ball_y_range_m))
        ball_y = float(opts["ball_y_m"]) if "ball_y_m" in opts else float(rng.uniform(-y_range, y_range))
        x0, _ = self.scene.ball.start_xy
        self.ball_start_xyz = np.array([x0, ball_y, self._ball_nominal_xyz[2]])
        self.world.reset_ball(self.ball_start_xyz)

        jitter = float(opts.get("bucket_jitter_m", self.config.bucket_jitter_m))
        k = self.scene.bucket
        centre = np.asarray(k.centre_xyz, dtype=float)
        if jitter > 0.0:
            centre = centre + np.array([rng.uniform(0.0, jitter), rng.uniform(-jitter, jitter), 0.0])
        self.world.set_base_pose("bucket", centre)
        self.bucket_xyz = np.array([centre[0], centre[1], k.rim_z])

        self._camera = self._base_camera
        if self._stager is not None:
            rc = self._randomization
            looks = sample_looks(rng, rc, self.scene)
            self._light = sample_light(rng, rc)
            self._camera = sample_camera(rng, rc, self._base_camera)
            distractors = sample_distractors(rng, rc, self.scene, self.ball_start_xyz,
                                             self.scene.ball.radius, self._stager.sizes)
            self._stager.apply_looks(looks, tuple(distractors))
        elif self.config.source == "detector" and self.config.randomize:
            self._light = randomize_appearance(self.world, rng)
        self.perception.reset()
        obs, extra = self._observe()
        return obs, {**self._info(False), **extra}

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        """Move the commanded tip by ``action * n``, run the physics, score (section 2.4)."""
        if self.done:
            raise RuntimeError("step() after the episode ended: call reset()")
        cfg = self.config
        a = np.clip(np.asarray(action, dtype=float).reshape(3), -1.0, 1.0)
        new_target = np.clip(self.target_xyz + a * cfg.action_scale_m, self._ws_min, self._ws_max)
        step_m = float(np.linalg.norm(new_target - self.target_xyz))
        self.target_xyz = new_target
        ik = inverse(new_target, cfg.phi_rad, self.scene.arm)
        ik_clamped = not bool(ik.reachable)
        self.world.control_joints(ik.q_rad)
        self.steps += 1
        for _ in range(cfg.control_substeps):
            self.world.step(1)
            if self.world.in_contact("arm", "ball"):
                self.contact = True
                break

        terminated = False
        if self.contact:
            self.world.stop_arm()
            self._rollout()
            assert self.ball_final_xyz is not None
            reward = phase2_reward(self.ball_final_xyz, self.bucket_xyz, self.success, cfg.reward)
            terminated = True
        else:
            reward = phase1_reward(self._tip_xyz(), self.world.position("ball"), self.bucket_xyz,
                                   step_m, cfg.reward)
        truncated = not terminated and self.steps >= cfg.max_steps
        self.done = terminated or truncated
        obs, extra = self._observe()
        return obs, float(reward), terminated, truncated, {**self._info(ik_clamped), **extra}

    def render(self) -> np.ndarray | None:  # type: ignore[override]
        """The top-down RGB frame ``(H, W, 3)`` uint8 with ``render_mode="rgb_array"``."""
        if self.render_mode != "rgb_array":
            return None
        return self._render_frame()

    def close(self) -> None:
        """Disconnect the simulator."""
        self.world.close()
