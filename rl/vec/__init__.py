"""Vectorising a :class:`~rl.spec.RunSpec`: seeded env thunks in the perception's wrappers, then
SB3's DummyVecEnv or SubprocVecEnv or the chunked pool (:mod:`~rl.vec.chunked_subproc`);
:func:`~rl.vec.factory.make_env` for one env, the entry point of ``gymnasium.make``."""
