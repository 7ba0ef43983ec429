"""The environment: world, robot and task joined into :class:`~rl.env.core.BucketStrikeEnv`, which
builds no perception (its observation is the oracle's); its config, the tasks (levels), the
observation layouts, the rewards and the recording wrapper.

The bottom of rl: imports sim and kinematics (and :mod:`vision.types` for the recorder's detections).
"""
