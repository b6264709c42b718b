"""Every `--help` shows its source texts whole: typer's help is rich markup, where a
`datagen[cycles]` would lose `[cycles]` as a style tag; group helps name every command."""

from __future__ import annotations

import pytest
import typer.main
import typer.rich_utils
from typer.testing import CliRunner

from datagen.cli import app

runner = CliRunner()


def _commands(cmd, path: tuple[str, ...] = ()):
    yield path, cmd
    for name, sub in getattr(cmd, "commands", {}).items():  # (typer vendors click)
        yield from _commands(sub, (*path, name))


ROOT = typer.main.get_command(app)
ALL = list(_commands(ROOT))


def _source(text: str) -> str:
    """A text as written in the code (the CLI escapes `[` for rich), whitespace collapsed."""
    return " ".join(text.replace("\\[", "[").split())


def _shown(args: list[str], monkeypatch) -> str:
    monkeypatch.setattr(typer.rich_utils, "MAX_WIDTH", 5000)  # no wrapping: one line each
    r = runner.invoke(app, [*args, "--help"])
    assert r.exit_code == 0, r.output
    return " ".join(r.output.replace("│", " ").split())


@pytest.mark.parametrize("path", [p for p, _ in ALL], ids=lambda p: " ".join(p) or "datagen")
def test_help_shows_every_text_as_written(path, monkeypatch):
    cmd = dict(ALL)[path]
    shown = _shown(list(path), monkeypatch)
    texts = [cmd.help or ""] + [p.help for p in cmd.params
                                if getattr(p, "help", None) and not getattr(p, "hidden", False)]
    for text in texts:
        assert _source(text) in shown, (path, text)
    for name, sub in getattr(cmd, "commands", {}).items():  # a group names what it holds
        assert name in shown and _source(sub.get_short_help_str(5000)) in shown


def test_the_specs_group_names_all_its_commands():
    specs = ROOT.commands["specs"]  # type: ignore[attr-defined]
    line = ROOT.commands["specs"].help.lower()  # type: ignore[attr-defined]
    assert set(specs.commands) == {"check", "preview", "export"}
    for verb in ("check", "preview", "export"):
        assert verb in line, line


def test_a_bracketed_word_survives_in_render_and_demo_help(monkeypatch):
    for cmd in ("render", "demo"):
        assert "datagen[cycles]" in _shown([cmd], monkeypatch)
