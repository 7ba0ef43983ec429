"""The docs stay true to the code: ``docs/cli.md`` is today's ``--help``, and every
``python -m PKG ...`` command quoted in README.md and docs/ parses with today's CLIs.

``python tests/test_docs.py`` (or ``make docs``) rewrites ``docs/cli.md``.
"""

from __future__ import annotations

import contextlib
import io
import os
import re
import shlex
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
CLI_DOC = ROOT / "docs" / "cli.md"
PACKAGES = ("sim", "datagen", "vision", "rl")
HELP_COLUMNS = "100"
COMMAND = re.compile(r"python -m (" + "|".join(PACKAGES) + r")\b")


def _cli(pkg: str):  # noqa: ANN202
    import importlib

    return importlib.import_module(f"{pkg}.cli")


def _help(pkg: str, argv: list[str]) -> str:
    """What ``python -m PKG ARGV --help`` prints, at a fixed width."""
    saved = os.environ.get("COLUMNS")
    os.environ["COLUMNS"] = HELP_COLUMNS
    out = io.StringIO()
    try:
        with contextlib.redirect_stdout(out):
            status = _cli(pkg).main([*argv, "--help"])
    finally:
        if saved is None:
            os.environ.pop("COLUMNS")
        else:
            os.environ["COLUMNS"] = saved
    assert status == 0, f"python -m {pkg} {' '.join(argv)} --help exited {status}"
    return "\n".join(line.rstrip() for line in out.getvalue().splitlines()).strip() + "\n"


def cli_reference() -> str:
    """``docs/cli.md``: every command's ``--help``, package by package."""
    lines = ["# CLI reference", "",
             "Made from each command's `--help` by `make docs` (`tests/test_docs.py` fails when it is",
             "out of date). Errors a user can cause print one line naming the thing and the fix, and",
             "exit with status 2.", ""]
    for pkg in PACKAGES:
        lines += [f"## `python -m {pkg}`", "", "```", _help(pkg, []).rstrip(), "```", ""]
        for cmd in _cli(pkg).COMMANDS:
            lines += [f"### `python -m {pkg} {cmd}`", "", "```", _help(pkg, [cmd]).rstrip(), "```", ""]
    return "\n".join(lines)


def quoted_commands(root: Path = ROOT) -> list[tuple[str, int, str]]:
    """``(file, line, command)`` for each ``python -m PKG ...`` in README.md and docs/*.md,
    in code blocks and in inline code; a trailing ``# comment`` is dropped. The usage lines of
    ``docs/cli.md`` (placeholders, not commands) are left out."""
    found = []
    for path in [root / "README.md", *sorted((root / "docs").glob("*.md"))]:
        if path == root / "docs" / "cli.md":
            continue
        fenced = False
        for n, line in enumerate(path.read_text().splitlines(), 1):
            if line.lstrip().startswith("```"):
                fenced = not fenced
                continue
            spans = [line] if fenced else re.findall(r"`([^`]+)`", line)
            for span in spans:
                m = COMMAND.search(span)
                if m and not span.lstrip().startswith("usage:"):
                    cmd = span[m.start():].split(" #")[0].strip()
                    found.append((str(path.relative_to(root)), n, cmd))
    return found


def parse_error(command: str) -> str | None:
    """None if ``command`` parses with today's CLI (nothing runs), else why not. A bare
    ``python -m PKG CMD`` (a command named in prose) need only name a command that exists."""
    import tyro

    words = shlex.split(command)[2:]  # drop "python -m"
    pkg, argv = words[0], words[1:]
    commands = _cli(pkg).COMMANDS
    if len(argv) <= 1:  # a command named in prose ("python -m vision train"): it must exist
        return None if not argv or argv[0] in commands else f"no command {argv[0]!r} in {sorted(commands)}"
    err = io.StringIO()
    try:
        with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
            tyro.extras.subcommand_cli_from_dict({k: c for k, (c, _) in commands.items()},
                                                 prog=f"python -m {pkg}", args=argv)
    except SystemExit as exc:
        if exc.code not in (0, None):
            return " ".join(err.getvalue().split())[-300:] or f"exit status {exc.code}"
    return None


def test_the_cli_reference_is_todays_help() -> None:
    assert CLI_DOC.exists(), "docs/cli.md is missing: run `make docs`"
    assert CLI_DOC.read_text() == cli_reference(), "docs/cli.md is out of date: run `make docs`"


def test_the_docs_quote_commands() -> None:
    files = {f for f, _, _ in quoted_commands()}
    assert "README.md" in files and len(quoted_commands()) >= 10


@pytest.mark.parametrize("where,command", [(f"{f}:{n}", c) for f, n, c in quoted_commands()])
def test_every_quoted_command_parses(where: str, command: str) -> None:
    problem = parse_error(command)
    assert problem is None, f"{where}: `{command}` no longer parses: {problem}"


def demo_commands(root: Path = ROOT) -> list[str]:
    """The ``python -m PKG ...`` commands of the Makefile's demo stages (``$(call stage,NAME,CMD,LOG[,NICE])``)."""
    found = []
    for line in (root / "Makefile").read_text().splitlines():
        m = re.match(r"\s*\$\(call stage,[^,]*,([^,]*),\w+(?:,\d+)?\)$", line)
        for part in (m.group(1).split("&&") if m else []):
            cmd = part.strip().replace("$(PY)", "python").replace("$(DEMO)", "runs/demo")
            if cmd.startswith("python -m "):
                found.append(cmd)
    return found


def test_every_demo_command_parses() -> None:
    commands = demo_commands()
    assert len(commands) >= 12 and any(" rl train " in c for c in commands)
    for command in commands:
        assert parse_error(command) is None, f"Makefile: `{command}` no longer parses: {parse_error(command)}"


def test_a_renamed_flag_is_caught(tmp_path: Path) -> None:
    (tmp_path / "docs").mkdir()
    (tmp_path / "README.md").write_text("Run `python -m sim snapshot --out runs/x --resolutoin 64`"
                                        " or `python -m sim snapshoot`.\n"
                                        "```\npython -m sim snapshot --out runs/y  # fine\n```\n")
    found = quoted_commands(tmp_path)
    assert [c for _, _, c in found] == ["python -m sim snapshot --out runs/x --resolutoin 64",
                                        "python -m sim snapshoot", "python -m sim snapshot --out runs/y"]
    assert [parse_error(c) is None for _, _, c in found] == [False, False, True]


if __name__ == "__main__":
    sys.path.insert(0, str(ROOT))
    CLI_DOC.write_text(cli_reference())
    print(f"wrote {CLI_DOC}")
