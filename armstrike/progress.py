"""Progress bars that are good on a terminal and quiet in a log file."""

from __future__ import annotations

import sys
from typing import Any

__all__ = ["LOG_INTERVAL_S", "progress", "stderr_is_terminal"]

LOG_INTERVAL_S = 60.0
"""When stderr is not a terminal, a bar writes a line at most this often, seconds."""


def stderr_is_terminal() -> bool:
    """Whether standard error is an interactive terminal."""
    try:
        return sys.stderr.isatty()
    except (AttributeError, ValueError):
        return False


def progress(iterable: Any = None, *, disable: bool = False, **kwargs: Any) -> Any:
    """A :class:`tqdm.tqdm` bar; redrawn at most every :data:`LOG_INTERVAL_S` off a terminal.

    On a terminal it behaves as tqdm does. In a log (``make demo > log``) tqdm's
    carriage-return frames would pile up several a second; here each redraw becomes
    its own line, once a minute, so a long job still shows that it is alive.
    """
    from tqdm import tqdm

    if stderr_is_terminal():
        return tqdm(iterable, disable=disable, **kwargs)

    class LogBar(tqdm):  # type: ignore[misc, valid-type]
        """Postfix and description changes wait for the next timed redraw."""

        def set_postfix(self, ordered_dict: Any = None, refresh: bool = False, **kw: Any) -> None:
            super().set_postfix(ordered_dict, refresh=refresh, **kw)

        def set_description(self, desc: str | None = None, refresh: bool = False) -> None:
            super().set_description(desc, refresh=refresh)

    kwargs.setdefault("mininterval", LOG_INTERVAL_S)
    kwargs.setdefault("maxinterval", LOG_INTERVAL_S)
    kwargs.setdefault("ascii", True)
    kwargs.setdefault("dynamic_ncols", False)
    kwargs.setdefault("ncols", 100)
    return LogBar(iterable, disable=disable, **kwargs)
