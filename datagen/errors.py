"""Domain errors. The CLI maps every `InputError` to one line on stderr and exit code 2."""

from __future__ import annotations

from pathlib import Path


class InputError(Exception):
    """Bad user input: a file, a key or a value that cannot be used.

    `where` names the file (and optionally the key) so the message is one actionable line.
    """

    def __init__(self, problem: str, where: str | Path | None = None) -> None:
        self.problem = problem
        self.where = str(where) if where is not None else None
        super().__init__(self.line())

    def line(self) -> str:
        return f"{self.where}: {self.problem}" if self.where else self.problem


def validation_line(e: Exception, key_word: str = "") -> str:
    """One line for a pydantic ValidationError: the first error's key and message (our
    validators' ValueErrors without pydantic's "Value error, " prefix), plus how many more."""
    errors = e.errors()  # type: ignore[attr-defined]
    first = errors[0]
    key = ".".join(str(x) for x in first["loc"])
    msg = first["msg"].removeprefix("Value error, ")
    more = f" (+{len(errors) - 1} more)" if len(errors) > 1 else ""
    return f"{key_word}{key}: {msg}{more}" if key else f"{msg}{more}"
