"""The simulated world: the only package that imports pybullet.

Public API: :class:`World` (arm, table, ball, bucket in one PyBullet client),
:func:`render` (RGB, class-id mask, metric depth from the top-down camera),
:class:`WindowRenderer` (the same pixels at the cost of the moving bodies), the
scene configs, the arm's URDF writer and the class ids of the masks.
"""

from sim.camera import Frame, LightConfig, render, render_window
from sim.classes import BASE_CLASS_NAMES, CLASS_IDS, CLASS_NAMES, class_names_of
from sim.compositor import WindowRenderer
from sim.config import (
    BallConfig,
    BucketConfig,
    ContactConfig,
    PhysicsConfig,
    SceneConfig,
    TableConfig,
)
from sim.urdf import arm_urdf
from sim.world import World

__all__ = [
    "BASE_CLASS_NAMES",
    "CLASS_IDS",
    "CLASS_NAMES",
    "BallConfig",
    "BucketConfig",
    "Frame",
    "LightConfig",
    "PhysicsConfig",
    "SceneConfig",
    "ContactConfig",
    "TableConfig",
    "WindowRenderer",
    "World",
    "arm_urdf",
    "class_names_of",
    "render",
    "render_window",
]
