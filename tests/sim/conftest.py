from __future__ import annotations

import pytest

from sim import World


@pytest.fixture(scope="module")
def world():
    w = World()
    yield w
    w.close()
