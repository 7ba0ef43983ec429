"""The environment: world, robot and task joined into :class:`~rl.env.core.BucketStrikeEnv` (no
perception), with its config, tasks, observation layouts, rewards and the recording wrapper.

Imports sim and kinematics only (and :mod:`vision.types` for the recorder's detections).
"""
