"""Command-line interface. Each command: parse -> config -> one call into datagen.jobs.

`core` holds the app and the one error handler every command is registered through; the
commands live by what they do: `specs`, `synthetic` (demo, render), `datasets` (the other
commands that write datasets), `bake` (bake-textures), `scoring` (refer, eval, filter) and
`outputs` (show, report, validate). Importing them registers them, in this order (the order
of `datagen --help`).
"""

from __future__ import annotations

import contextlib
import sys
from collections.abc import Iterator

# isort: off
# importing a module registers its commands: this order is the order of `datagen --help`
from datagen.cli import specs  # noqa: F401
from datagen.cli import synthetic  # noqa: F401
from datagen.cli import datasets  # noqa: F401
from datagen.cli import bake  # noqa: F401
from datagen.cli import scoring  # noqa: F401
from datagen.cli import outputs  # noqa: F401
# isort: on
from datagen.cli.core import app, err

__all__ = ["app", "run"]


def run() -> None:
    """The `datagen` entry point: the typer app, with command-line usage errors (an unknown
    option, a value out of range) as one line `error: ...` and exit code 2, like every
    other bad input."""
    try:
        with _only_the_named_command(sys.argv[1:]):
            rc = app(prog_name="datagen", standalone_mode=False)
    except (KeyboardInterrupt, EOFError):
        err.print("aborted", highlight=False)
        sys.exit(130)
    except Exception as e:  # click's UsageError / BadParameter (typer vendors click)
        fmt = getattr(e, "format_message", None)
        if fmt is None or not hasattr(e, "exit_code"):
            raise
        ctx = getattr(e, "ctx", None)
        where = f"{ctx.command_path}: " if ctx is not None else ""
        if fmt():  # (no arguments at all: the help was shown, nothing to add)
            # (typer checks a choice with pydantic, whose message starts "Value error, ")
            text = fmt().replace(": Value error, ", ": ", 1)
            err.print(f"error: {where}{text}", markup=False, highlight=False, soft_wrap=True)
        sys.exit(2)
    sys.exit(rc if isinstance(rc, int) else 0)


#: the root's own options (datagen/cli/core.py main): they may come before the command
_ROOT_FLAGS = ("-v", "--verbose")


@contextlib.contextmanager
def _only_the_named_command(argv: list[str]) -> Iterator[None]:
    """The app with just the command (or command group) that `argv` names. Typer builds the
    click parameters of every registered command when the app starts, ~40 ms for all of
    them; a run needs one. For anything else (no command, `--help`, `--version`, a name
    that is not a command) the app keeps every command, so help and errors list them all."""
    words = [a for a in argv if a not in _ROOT_FLAGS]
    name = words[0] if words else ""
    commands = [c for c in app.registered_commands if _name(c) == name]
    groups = [g for g in app.registered_groups if g.name == name]
    if len(commands) + len(groups) != 1:
        yield
        return
    saved = app.registered_commands, app.registered_groups
    app.registered_commands, app.registered_groups = commands, groups
    try:
        yield
    finally:
        app.registered_commands, app.registered_groups = saved


def _name(info: object) -> str:
    """A command's name as typer derives it (the function's name, with dashes)."""
    name = getattr(info, "name", None)
    callback = getattr(info, "callback", None)
    return name or (callback.__name__.lower().replace("_", "-") if callback else "")
