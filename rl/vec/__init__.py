"""Vectorising: seeded env thunks, then SB3's DummyVecEnv or SubprocVecEnv or the chunked pool."""
