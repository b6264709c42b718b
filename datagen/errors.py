"""Domain errors. The CLI maps every `InputError` to one line on stderr and exit code 2."""

from __future__ import annotations

import difflib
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


class RunComplete(Exception):  # noqa: N818 - not an error: the CLI exits 0
    """The same command has already finished in this output folder: nothing to do."""

    def __init__(self, out: str | Path) -> None:
        self.out = str(out)
        super().__init__(self._message())

    def _message(self) -> str:
        """Says so when the run was made with other versions of the libraries that shape
        its bytes (dataset.json "libraries"): the folder is complete, but not what this
        stack would make."""
        import json

        from datagen.versions import version_change

        try:
            recorded = json.loads((Path(self.out) / "dataset.json").read_text()).get(
                "libraries")
        except (OSError, ValueError, AttributeError):
            recorded = None
        change = version_change(recorded)
        if change is None:
            return f"{self.out} is complete; nothing to do"
        return (f"{self.out} is complete; nothing to do. It was made with other library "
                f"versions ({change}): a new run here would not give the same bytes; pass "
                "--overwrite to make it again with these")


def validation_line(e: Exception, key_word: str = "") -> str:
    """One line for a pydantic ValidationError: the first error's key and message (our
    validators' ValueErrors without pydantic's "Value error, " prefix), plus how many more.
    An unknown key gets the closest valid key of its model as a suggestion."""
    errors = e.errors()  # type: ignore[attr-defined]
    first = errors[0]
    key = ".".join(str(x) for x in first["loc"])
    msg = first["msg"].removeprefix("Value error, ")
    if first["type"] == "extra_forbidden":
        valid = _keys_at(getattr(e, "title", ""), first["loc"][:-1])
        close = difflib.get_close_matches(str(first["loc"][-1]), valid, n=1, cutoff=0.6)
        msg = "unknown key" + (f"; did you mean `{close[0]}`?" if close else
                               f" (valid: {', '.join(sorted(valid))})" if valid else "")
    more = f" (+{len(errors) - 1} more)" if len(errors) > 1 else ""
    return f"{key_word}{key}: {msg}{more}" if key else f"{msg}{more}"


def _keys_at(model_name: str, loc: tuple) -> list[str]:
    """The field names of the pydantic model named `model_name` (the error's title), or of
    the nested model at `loc` inside it; [] when not found."""
    from pydantic import BaseModel

    def subclasses(c: type) -> list[type]:
        out: list[type] = [c]
        children: list[type] = c.__subclasses__()
        for d in children:
            out += subclasses(d)
        return out

    model = next((c for c in subclasses(BaseModel) if c.__name__ == model_name), None)
    for part in loc:
        if model is None or isinstance(part, int):
            continue  # list items: the same model
        field = model.model_fields.get(str(part))  # type: ignore[attr-defined]
        ann = field.annotation if field is not None else None
        args = [ann, *getattr(ann, "__args__", ())]
        model = next((a for a in args if isinstance(a, type) and issubclass(a, BaseModel)),
                     None)
    return list(model.model_fields) if model is not None else []  # type: ignore[attr-defined]
