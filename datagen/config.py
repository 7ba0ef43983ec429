"""Configuration of dataset rendering: the randomisation ranges and the presets.

The ranges and the presets live in :mod:`sim.randomization` (rl's detector mode
draws looks from the same ones); they are re-exported here for datagen's users.
Every range is a ``(low, high)`` pair sampled uniformly unless its docstring says
otherwise. The values drawn for each frame are recorded in its metadata.
"""

from __future__ import annotations

from sim.randomization import (
    PRESETS,
    RandomizationConfig,
    load_randomization,
    preset,
    randomization_from_dict,
)

__all__ = ["PRESETS", "RandomizationConfig", "load_randomization", "preset", "randomization_from_dict"]
