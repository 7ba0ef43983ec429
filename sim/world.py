"""The simulated world: one thin class that owns a PyBullet client.

In the manner of panda-gym's ``PyBullet`` class: bodies are addressed by name
(``"arm"``, ``"table"``, ``"ball"``, ``"bucket"``, the calibration markers of a level that has
them, and any distractors), every
getter returns a numpy array, and nothing above :mod:`sim` imports pybullet.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Sequence

import numpy as np

from kinematics import inverse
from sim._quiet import quiet_c_output
from sim.bodies import (
    arm_body,
    ball_body,
    bucket_body,
    marker_bodies,
    obstacle_bodies,
    rectangles_body,
    sphere_body,
    static_boxes,
    table_body,
)
from sim.classes import CLASS_IDS
from sim.config import SceneConfig
from sim.urdf import JOINT_INDICES, TIP_LINK_INDEX

with quiet_c_output():  # pybullet prints its build time (to fd 2) when first imported
    import pybullet as pb
    from pybullet_utils.bullet_client import BulletClient

__all__ = ["World"]


_PARKED_Z = -5.0
"""Where an unused obstacle post waits, metres (far under the table and the bucket)."""


class World:
    """The arm, table, ball and bucket in one PyBullet physics client.

    Args:
        scene: the scene to build; every length in metres.
        gui: open PyBullet's GUI instead of a headless DIRECT client.

    The world is deterministic: the same sequence of calls gives the same
    states, bit for bit; and a restored snapshot goes on as a fresh world in that state
    would, whatever the world simulated before (:meth:`restore_state`).
    """

    def __init__(self, scene: SceneConfig | None = None, gui: bool = False) -> None:
        self.scene = scene if scene is not None else SceneConfig()
        with quiet_c_output():  # connecting prints "argv[0]=" (to fd 1)
            self.client = BulletClient(connection_mode=pb.GUI if gui else pb.DIRECT)
        self.bodies: dict[str, int] = {}
        self._body_class: dict[int, int] = {}
        self._moving: list[str] = []  # bodies with a link of some mass: the arm, the ball
        self._contactless: dict[int, bool] = {}  # each snapshot's: taken with no contact point
        self._lut: np.ndarray | None = None
        self._build()

    # ------------------------------------------------------------------ building
    def _build(self) -> None:
        c, s = self.client, self.scene
        # The simple broadphase holds exactly the pairs whose boxes overlap at this step. The
        # default (a tree) drops a pair whose boxes have parted only when its round-robin
        # clean-up reaches it, some steps later, how many depending on everything the world
        # simulated before (a restored snapshot does not reset it); the stale ball-bat pair
        # joins the ball's and the arm's simulation islands, whose solvers stop each at its own
        # residual, so an episode's floats depended on the episodes before it. Its 65,536 proxy
        # slots cost 6 MiB a world.
        c.resetSimulation(flags=pb.RESET_USE_SIMPLE_BROADPHASE)
        c.setGravity(0.0, 0.0, s.physics.gravity)
        c.setPhysicsEngineParameter(
            fixedTimeStep=s.physics.time_step,
            numSolverIterations=s.physics.solver_iterations,
            deterministicOverlappingPairs=1,
        )
        self._register("arm", arm_body(c, s), "arm")
        self._register("table", table_body(c, s), "table")
        self._register("ball", ball_body(c, s), "ball")
        self._register("bucket", bucket_body(c, s), "bucket")
        for name, body in marker_bodies(c, s):  # the calibration markers, labelled "table"
            self._register(name, body, "table")
        for name, body in obstacle_bodies(c, s, _PARKED_Z):  # one post per slot and radius, parked
            self._register(name, body, "obstacle")
        # In the paper's level the arm never touches the table (the bat swings above it);
        # filtering the pair keeps grazing contacts from stalling the joints.
        if not s.contacts.arm_table_collision:
            for link in range(-1, c.getNumJoints(self.bodies["arm"])):
                c.setCollisionFilterPair(self.bodies["arm"], self.bodies["table"], link, -1, 0)
        self.reset_arm(inverse(np.asarray(s.start_tip_xyz), arm=s.arm).q_rad)
        self.reset_ball(np.asarray(s.ball_start_xyz))

    def _register(self, name: str, body: int, class_name: str) -> int:
        self.bodies[name] = body
        self._body_class[body] = CLASS_IDS[class_name]
        self._lut = None
        c = self.client
        if any(c.getDynamicsInfo(body, link)[0] > 0 for link in range(-1, c.getNumJoints(body))):
            self._moving.append(name)
        return body

    def place_obstacles(self, posts: Sequence[tuple[float, float, int]]) -> None:
        """Stand post ``i`` at ``posts[i] = (x, y, size)`` (``size`` an index into the radii) on
        the table; park every other post (slots beyond ``len(posts)``, and the other sizes)."""
        o = self.scene.obstacles
        if o is None:
            if posts:
                raise ValueError("this world has no obstacles (SceneConfig.obstacles is None)")
            return
        if len(posts) > o.slots:
            raise ValueError(f"{len(posts)} posts for {o.slots} obstacle slots")
        z = self.scene.table.top_z + o.height_m / 2.0
        for slot in range(o.slots):
            for k in range(len(o.radii_m)):
                here = slot < len(posts) and int(posts[slot][2]) == k
                xyz = [float(posts[slot][0]), float(posts[slot][1]), z] if here else [0.0, 0.0, _PARKED_Z]
                self.client.resetBasePositionAndOrientation(self.bodies[o.name(slot, k)], xyz, [0, 0, 0, 1])

    def add_box(
        self,
        name: str,
        half_extents_xyz: Sequence[float],
        xyz: Sequence[float],
        rgba: Sequence[float],
        class_name: str = "background",
        collide: bool = True,
    ) -> int:
        """Add a static box; ``class_name`` labels it in masks (default: background).

        ``collide=False`` makes it visual only (nothing bumps into it).
        """
        body = static_boxes(self.client, [list(half_extents_xyz)], [[0.0, 0.0, 0.0]], [rgba], xyz, collide)
        return self._register(name, body, class_name)

    def add_sphere(
        self,
        name: str,
        radius: float,
        xyz: Sequence[float],
        rgba: Sequence[float],
        class_name: str = "background",
        collide: bool = True,
    ) -> int:
        """Add a static sphere of ``radius`` metres; ``class_name`` labels it in masks."""
        return self._register(name, sphere_body(self.client, radius, xyz, rgba, collide), class_name)

    def add_visual_rectangles(
        self,
        name: str,
        rects_xy: Sequence[tuple[float, float, float, float]],
        z: float,
        uv_of: Callable[[float, float], tuple[float, float]],
        rgba: Sequence[float],
        class_name: str = "background",
    ) -> int:
        """Add one visual-only body of flat rectangles facing +z at height ``z``.

        Args:
            name: body name.
            rects_xy: ``(x0, y0, x1, y1)`` of each rectangle, world metres.
            z: their height, world metres.
            uv_of: texture coordinates of a point ``(x, y)``.
            rgba: colour.
            class_name: label in masks.
        """
        return self._register(name, rectangles_body(self.client, rects_xy, z, uv_of, rgba), class_name)

    def add_distractor(
        self, name: str, half_extents_xyz: Sequence[float], xyz: Sequence[float], rgba: Sequence[float]
    ) -> int:
        """Add a static box that belongs to no class (labelled background in masks)."""
        return self.add_box(name, half_extents_xyz, xyz, rgba, "background")

    # ------------------------------------------------------------------ state
    def reset_arm(self, q_rad: np.ndarray) -> None:
        """Teleport the joints to ``q_rad`` (4,), radians, at rest, and hold them there."""
        arm = self.bodies["arm"]
        for j, q in zip(JOINT_INDICES, np.asarray(q_rad, dtype=float), strict=True):
            self.client.resetJointState(arm, j, float(q), 0.0)
        self.control_joints(q_rad)

    def reset_ball(self, xyz: np.ndarray) -> None:
        """Place the ball's centre at ``xyz`` (3,), metres, at rest."""
        self.set_base_pose("ball", xyz)

    def set_base_pose(
        self, name: str, xyz: np.ndarray, quat_xyzw: Sequence[float] = (0.0, 0.0, 0.0, 1.0)
    ) -> None:
        """Teleport body ``name`` to position ``xyz`` (metres) and orientation, at rest."""
        body = self.bodies[name]
        self.client.resetBasePositionAndOrientation(body, list(map(float, xyz)), list(quat_xyzw))
        self.client.resetBaseVelocity(body, [0.0, 0.0, 0.0], [0.0, 0.0, 0.0])

    def set_velocity(self, name: str, velocity_xyz: np.ndarray,
                     angular_velocity_xyz: np.ndarray | None = None) -> None:
        """Give body ``name`` a linear velocity ``(3,)``, m/s, and an angular one, rad/s (None:
        no spin)."""
        spin = [0.0, 0.0, 0.0] if angular_velocity_xyz is None else list(map(float, angular_velocity_xyz))
        self.client.resetBaseVelocity(self.bodies[name], list(map(float, velocity_xyz)), spin)

    def control_joints(self, q_target_rad: np.ndarray) -> None:
        """Command joint position targets ``(4,)``, radians, within force and velocity limits."""
        arm, cfg = self.bodies["arm"], self.scene.arm
        for j, q in zip(JOINT_INDICES, np.asarray(q_target_rad, dtype=float), strict=True):
            self.client.setJointMotorControl2(
                arm,
                j,
                pb.POSITION_CONTROL,
                targetPosition=float(q),
                force=cfg.max_force[j],
                maxVelocity=cfg.max_velocity[j],
            )

    def stop_arm(self) -> None:
        """Hold the joints where they are now (the paper's "the arm stops" after contact)."""
        self.control_joints(self.joint_angles())

    def step(self, n: int | None = None) -> None:
        """Advance the physics by ``n`` time steps (default: one control step,
        ``physics.substeps``)."""
        for _ in range(self.scene.physics.substeps if n is None else n):
            self.client.stepSimulation()

    def forget_contacts(self, name: str) -> None:
        """Drop body ``name``'s broadphase pairs, and with them the contact points Bullet keeps
        for it (persistent manifolds, with their cached impulses), as in a fresh world.

        PyBullet rebuilds a body's broadphase proxies when a collision filter of it changes; a
        rule for its base against itself filters nothing. The simple broadphase gives each
        proxy its old slot back: the ids, and the order of pairs and solver rows, stay a fresh
        world's."""
        body = self.bodies[name]
        self.client.setCollisionFilterPair(body, body, -1, -1, 1)

    def save_state(self) -> int:
        """Snapshot the whole simulation in memory; returns an id for :meth:`restore_state`."""
        state_id = self.client.saveState()
        self._contactless[state_id] = not self.client.getContactPoints()
        return state_id

    def restore_state(self, state_id: int) -> None:
        """Return to a snapshot taken by :meth:`save_state`, as a fresh world in that state.

        PyBullet's restoreState sets poses, velocities and joints, and the contact points from
        a snapshot that holds some. From one that holds none (taken before any step, as the
        env's and datagen's are) it would leave the points of the steps since, with their
        cached impulses; so then every body that moves (the arm, the ball) forgets its contacts
        (:meth:`forget_contacts`). Every pair has a moving body in it (static bodies do not
        pair), so the world holds no pair and no contact point, as a fresh one."""
        self.client.restoreState(stateId=state_id)
        if self._contactless.get(state_id, False):
            for name in self._moving:
                self.forget_contacts(name)

    def remove_state(self, state_id: int) -> None:
        """Free a snapshot."""
        self.client.removeState(state_id)
        self._contactless.pop(state_id, None)

    # ------------------------------------------------------------------ getters
    def joint_angles(self) -> np.ndarray:
        """Measured joint angles q1..q4 as (4,), radians."""
        states = self.client.getJointStates(self.bodies["arm"], list(JOINT_INDICES))
        return np.array([s[0] for s in states])

    def joint_velocities(self) -> np.ndarray:
        """Measured joint velocities as (4,), rad/s."""
        states = self.client.getJointStates(self.bodies["arm"], list(JOINT_INDICES))
        return np.array([s[1] for s in states])

    def tip_pose(self) -> tuple[np.ndarray, np.ndarray]:
        """Bat tip frame (DH frame 4) as PyBullet reports it: position (3,) m, quaternion xyzw (4,)."""
        state = self.client.getLinkState(
            self.bodies["arm"], TIP_LINK_INDEX, computeForwardKinematics=True
        )
        return np.array(state[4]), np.array(state[5])

    def tip_xyz(self) -> np.ndarray:
        """Bat tip position as (x, y, z), metres, world."""
        return self.tip_pose()[0]

    def tip_velocity(self) -> np.ndarray:
        """Bat tip linear velocity (3,), m/s, world."""
        state = self.client.getLinkState(
            self.bodies["arm"], TIP_LINK_INDEX, computeLinkVelocity=True, computeForwardKinematics=True
        )
        return np.array(state[6])

    def position(self, name: str) -> np.ndarray:
        """Base position of body ``name`` as (x, y, z), metres, world."""
        return np.array(self.client.getBasePositionAndOrientation(self.bodies[name])[0])

    def velocity(self, name: str) -> np.ndarray:
        """Base linear velocity of body ``name`` as (vx, vy, vz), m/s, world."""
        return np.array(self.client.getBaseVelocity(self.bodies[name])[0])

    def in_contact(self, name_a: str, name_b: str) -> bool:
        """Whether bodies ``name_a`` and ``name_b`` touch after the last step."""
        return bool(self.client.getContactPoints(self.bodies[name_a], self.bodies[name_b]))

    # ------------------------------------------------------------------ appearance
    def set_color(self, name: str, rgba: Sequence[float], link: int = -1) -> None:
        """Recolour one link of body ``name`` (-1: the base)."""
        self.client.changeVisualShape(self.bodies[name], link, rgbaColor=list(rgba))

    def load_texture(self, path: str | os.PathLike[str]) -> int:
        """Load an image file as a texture; returns its id for :meth:`set_appearance`."""
        return self.client.loadTexture(os.fspath(path))

    def set_appearance(self, name: str, rgba: Sequence[float], texture_id: int) -> None:
        """Give every link of body ``name`` a texture, tinted by ``rgba`` (texture x colour)."""
        body = self.bodies[name]
        for link in range(-1, self.client.getNumJoints(body)):
            self.client.changeVisualShape(
                body, link, rgbaColor=list(rgba), textureUniqueId=texture_id
            )

    def class_lut(self) -> np.ndarray:
        """Look-up table from ``body id + 1`` to class id (index 0 is "no body": background).

        Built once and again only after a body is added (render calls it every frame).
        """
        if self._lut is None:
            self._lut = np.zeros(max(self._body_class) + 2, dtype=np.uint8)
            for body, cls in self._body_class.items():
                self._lut[body + 1] = cls
        return self._lut

    def close(self) -> None:
        """Disconnect the PyBullet client."""
        try:
            self.client.disconnect()
        except pb.error:
            pass

    def __enter__(self) -> World:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
