"""Perception: what an env sees turned into ball and bucket estimates, as wrappers.

- :mod:`~rl.perception.core`: views, estimates, sources (oracle, detector), the last-estimate
  filter and :class:`~rl.perception.core.Perception`, the batched estimator;
- :mod:`~rl.perception.noise`: the injected estimate noise (:class:`~rl.perception.noise.EstimateNoiser`);
- :mod:`~rl.perception.pixels`: the pixels source, the frame itself in place of the estimates;
- :mod:`~rl.perception.tracking`: the tracker filter (vision's ``BallTracker`` per env);
- :mod:`~rl.perception.calibration`: ``SceneCalibrator``, each episode's camera from the
  table's markers (``calibration="scene"``, through ``vision.calibration``);
- :mod:`~rl.perception.wrappers`: ``Sensor`` (each env's frames, windows, calibration,
  latency), ``PerceptionVecEnv`` (perception over a batch of sensed envs: the estimator, the
  estimate noise, the observations) and ``PerceivedEnv`` (one env as a batch of one);
- :mod:`~rl.perception.detectors`: ``DetectorSpec`` and ``load_detector``;
- :mod:`~rl.perception.factory`: builds all of it (``wrappers_for``, ``perceive``, ``perceive_vec``);
- :mod:`~rl.perception.colour_detector`: the colour-threshold stand-in.

Imports :mod:`rl.env` only (and vision's types, tracker and calibration).
"""
