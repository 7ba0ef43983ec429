"""Range checks of the values a user gives: one :class:`~armstrike.UserError` line each.

Every command's options go through these at the CLI's edge (each config dataclass's
``__post_init__``, which tyro runs while it parses), and so do the values read back from
files a user can edit (``detector.json``, ``tracker.json``): a NaN, a negative count or
a fraction over 1 is refused before anything is created, naming the option (``--lr``) or
the file and field, and the range that would do. Each check returns the value, so that it
reads as an assignment.
"""

from __future__ import annotations

import math
from collections.abc import Collection
from typing import Any

from armstrike.cli import UserError

__all__ = ["check_at_least", "check_choice", "check_finite", "check_range"]


def _fail(name: str, value: Any, need: str, hint: str) -> UserError:
    return UserError(f"{name} {value!r}: {need}" + (f"; {hint}" if hint else ""))


def _number(name: str, value: Any, hint: str) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise _fail(name, value, "must be a number", hint)
    return value


def check_finite(name: str, value: Any, hint: str = "") -> float:
    """``value`` if it is a finite number (not NaN or infinite), else :class:`UserError`.

    Args:
        name: what the value is, as the user wrote it: ``"--lr"``, ``"detector.json: ball_radius_m"``.
        value: the value.
        hint: appended to the message: how to fix it.
    """
    if not math.isfinite(_number(name, value, hint)):
        raise _fail(name, value, "must be a finite number", hint)
    return value


def check_range(name: str, value: Any, low: float | None = None, high: float | None = None, *,
                low_open: bool = False, high_open: bool = False, hint: str = "") -> float:
    """``value`` if it is finite and in ``[low, high]`` (an open end with ``low_open`` /
    ``high_open``; None: unbounded), else :class:`UserError` naming ``name`` and the range."""
    check_finite(name, value, hint)
    below = low is not None and (value <= low if low_open else value < low)
    above = high is not None and (value >= high if high_open else value > high)
    if below or above:
        if high is None:
            need = f"must be {'greater than' if low_open else 'at least'} {low:g}"
        elif low is None:
            need = f"must be {'less than' if high_open else 'at most'} {high:g}"
        else:
            need = (f"must lie in {'(' if low_open else '['}{low:g}, {high:g}{')' if high_open else ']'}")
        raise _fail(name, value, need, hint)
    return value


def check_at_least(name: str, value: Any, low: int = 1, hint: str = "", *, high: int | None = None) -> int:
    """``value`` if it is an integer ``>= low`` (a count: frames, workers, threads) and, with
    ``high``, ``<= high`` (a bound that fits the machine; ``hint`` names it), else
    :class:`UserError` (``"--frames -3: must be at least 1"``, ``"--frames 10**12: must be at
    most 10000000; ..."``)."""
    if isinstance(value, bool) or not isinstance(value, int):
        raise _fail(name, value, "must be a whole number", hint)
    if value < low:
        raise _fail(name, value, f"must be at least {low}", hint)
    if high is not None and value > high:
        raise _fail(name, value, f"must be at most {high}", hint)
    return value


def check_choice(name: str, value: Any, choices: Collection[Any], hint: str = "") -> Any:
    """``value`` if it is one of ``choices``, else :class:`UserError` listing them."""
    if value not in choices:
        listed = ", ".join(str(c) for c in choices)
        raise UserError(f"unknown {name} {value!r}: use one of {listed}" + (f"; {hint}" if hint else ""))
    return value
