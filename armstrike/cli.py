"""What every ``python -m PKG`` command shares: user errors, JSON reading and the runner.

Standard library only at import time; tyro is imported when a CLI runs.
"""

from __future__ import annotations

import json
import logging
import os
import sys
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Annotated, Any, Union, get_type_hints

__all__ = ["UserError", "renamed", "read_json", "run_cli"]


class UserError(Exception):
    """An error the user can fix: printed as one line, exit status 2, no traceback.

    The message should name the thing that is wrong and say how to fix it.
    """


def read_json(path: str | os.PathLike[str], missing_hint: str = "", invalid_hint: str = "") -> Any:
    """The JSON document in ``path``; a missing or invalid file raises :class:`UserError`.

    Args:
        path: the file.
        missing_hint: appended to the "missing" message, saying how to make the file.
        invalid_hint: appended to the "not valid JSON" message, saying how to mend it.
    """
    path = Path(path)
    try:
        return json.loads(path.read_text())
    except FileNotFoundError as exc:
        raise UserError(f"{path}: missing" + (f": {missing_hint}" if missing_hint else "")) from exc
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise UserError(f"{path}: not valid JSON ({exc})" + (f": {invalid_hint}" if invalid_hint else "")) from exc


_RENAMED: dict[str, str] = {}
"""Each earlier flag a :func:`renamed` field still takes, and the flag it is now."""


def renamed(name: str, *was: str) -> Any:
    """A field's command-line name (``"looks"``: ``--looks``), its earlier flags (``"--appearance"``)
    still accepted, with a warning: ``field: Annotated[str, renamed("looks", "--appearance")]``.
    Evaluated when the command line is parsed (tyro is imported then, not with the config)."""
    import tyro

    _RENAMED.update({old: f"--{name}" for old in was})
    return tyro.conf.arg(name=name, aliases=was)


def _warn_renamed(args: Sequence[str], config: Any) -> None:
    """One warning for each earlier flag of ``config``'s command in ``args`` (another command may
    still use the same word for something else: ``rl scan --model`` is its landing model)."""
    earlier: dict[str, str] = {}
    for hint in get_type_hints(type(config), include_extras=True).values():
        for meta in getattr(hint, "__metadata__", ()):
            earlier |= {a: _RENAMED[a] for a in (getattr(meta, "aliases", None) or ()) if a in _RENAMED}
    for old in dict.fromkeys(a.split("=", 1)[0] for a in args if a.startswith("--")):
        if old in earlier:
            logging.getLogger("armstrike").warning("%s is now %s (the earlier name still works)", old, earlier[old])


def run_cli(
    prog: str,
    description: str,
    commands: Mapping[str, tuple[type, Callable[[Any], int | None]]],
    argv: Sequence[str] | None,
    defaults: Mapping[str, Callable[[Sequence[str]], Any]] | None = None,
    aliases: Mapping[str, str] | None = None,
) -> int:
    """Parse ``argv`` into one subcommand's frozen config and run its handler.

    Args:
        prog: program name shown in ``--help`` (for example ``"python -m sim"``).
        description: one paragraph for ``--help``.
        commands: subcommand name -> (config dataclass, handler taking it).
        argv: arguments without the program name; None reads ``sys.argv``.
        defaults: subcommand name -> a function of that subcommand's arguments giving the
            config whose values are its defaults (``rl train``: the level's recipe); may raise
            :class:`UserError`.
        aliases: an earlier name of a subcommand -> its name (``bench`` -> ``benchmark``), still
            accepted.

    A config's ``__post_init__`` may raise :class:`UserError` for a value out of range
    (:mod:`armstrike.checks`): tyro runs it while parsing, so the value is refused before the
    handler creates anything.

    Returns:
        The process exit status: 0 on success, 2 for a :class:`UserError` (while parsing or
        running) or a bad command line, 130 when interrupted.
    """
    import tyro

    logging.basicConfig(level=logging.INFO, format="%(levelname)s %(name)s: %(message)s")
    args = list(argv) if argv is not None else sys.argv[1:]
    if args and args[0] in (aliases or {}):
        logging.getLogger("armstrike").warning("%s is now %s (the earlier name still works)", args[0],
                                               aliases[args[0]])  # type: ignore[index]
        args[0] = aliases[args[0]]  # type: ignore[index]
    try:
        chosen = args[0] if args and args[0] in (defaults or {}) else None
        if chosen is None:
            config = tyro.extras.subcommand_cli_from_dict(
                {name: cls for name, (cls, _) in commands.items()}, prog=prog, description=description, args=args)
        else:
            default = defaults[chosen](args[1:])  # type: ignore[index]
            choices = tuple(Annotated[cls, tyro.conf.subcommand(name=name, **({"default": default} if name == chosen
                                                                            else {}))]
                            for name, (cls, _) in commands.items())
            config = tyro.cli(
                Union[choices],  # type: ignore[valid-type]  # noqa: UP007 (a union built at run time)
                prog=prog, description=description, args=args)
    except SystemExit as exc:  # --help, or a malformed command line (tyro printed why)
        return exc.code if isinstance(exc.code, int) else (0 if exc.code is None else 2)
    except UserError as exc:  # a value refused by its config's __post_init__, which tyro ran
        print(f"error: {exc}", file=sys.stderr)
        return 2
    _warn_renamed(args, config)
    handler = next(fn for cls, fn in commands.values() if isinstance(config, cls))
    try:
        status = handler(config)
    except UserError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130
    return 0 if status is None else int(status)
