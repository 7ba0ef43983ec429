"""``python -m rl train``: PPO on a BucketStrike env into a self-describing run folder
(:mod:`~rl.training.train`), with its callbacks (:mod:`~rl.training.callbacks`)."""
