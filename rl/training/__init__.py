"""``python -m rl train``: PPO on a BucketStrike env into a self-describing run folder
(:mod:`~rl.training.train`), its arguments (:mod:`~rl.training.config`), its callbacks
(:mod:`~rl.training.callbacks`) and the run folder read back (:mod:`~rl.training.run`)."""
