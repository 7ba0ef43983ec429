"""matplotlib for commands that write plot files."""

from __future__ import annotations

import sys
from typing import Any

__all__ = ["pyplot"]


def pyplot() -> Any:
    """``matplotlib.pyplot`` for writing figures to files.

    The Agg backend (no display needed) unless pyplot is already imported: a notebook that
    runs a command in-process keeps its inline backend, so its own ``plt.show()`` still draws
    afterwards (switching to Agg there silently blanked every later figure).
    """
    import matplotlib

    if "matplotlib.pyplot" not in sys.modules:
        matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt
