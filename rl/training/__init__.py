"""``python -m rl train``: PPO on a BucketStrike env into a self-describing run folder."""
