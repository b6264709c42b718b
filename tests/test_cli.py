"""CLI adapter tests (typer CliRunner): exit codes, one-line errors, nothing half-written."""

from __future__ import annotations

import json

from typer.testing import CliRunner

from datagen import __version__
from datagen.cli import app

runner = CliRunner()


def test_version_and_help():
    r = runner.invoke(app, ["--version"])
    assert r.exit_code == 0 and __version__ in r.output
    r = runner.invoke(app, ["--help"])
    for cmd in ("demo", "validate", "specs"):
        assert cmd in r.output


def test_specs_check_passes_on_shipped_specs():
    r = runner.invoke(app, ["specs", "check"])
    assert r.exit_code == 0, r.output


def test_bad_spec_is_one_line_exit_2(tmp_path):
    (tmp_path / "bad.yaml").write_text("name: x\nid: 1\nmesh: m.obj\nparts: []\n")
    r = runner.invoke(app, ["specs", "preview", str(tmp_path / "bad.yaml"), "--out",
                            str(tmp_path / "p.png")])
    assert r.exit_code == 2
    assert "bad.yaml" in r.output and "parts" in r.output
    assert not (tmp_path / "p.png").exists()


def test_specs_preview_writes_png(tmp_path, repo):
    out = tmp_path / "p.png"
    r = runner.invoke(app, ["specs", "preview", str(repo / "part_specs/mallet.yaml"), "--out",
                            str(out), "--size", "96"])
    assert r.exit_code == 0, r.output
    assert out.read_bytes()[:4] == b"\x89PNG"


def test_demo_bad_input_writes_nothing(tmp_path):
    for args in (["--resolution", "0x480"], ["--resolution", "big"],
                 ["--objects", "mallet,unicorn"]):
        out = tmp_path / "o"
        r = runner.invoke(app, ["demo", "--out", str(out), *args])
        assert r.exit_code == 2, (args, r.output)
        assert r.output.count("\n") <= 2 and "error:" in r.output
        assert not out.exists()


def test_demo_refuses_non_empty_out_without_resume(tmp_path):
    out = tmp_path / "o"
    out.mkdir()
    (out / "x").write_text("keep")
    r = runner.invoke(app, ["demo", "--out", str(out), "--images", "1"])
    assert r.exit_code == 2 and "--resume" in r.output
    assert (out / "x").read_text() == "keep"


def test_validate_reports_broken_dataset(tmp_path):
    out = tmp_path / "d"
    r = runner.invoke(app, ["demo", "--out", str(out), "--images", "2", "--resolution",
                            "128x96"])
    assert r.exit_code == 0, r.output
    assert runner.invoke(app, ["validate", str(out)]).exit_code == 0
    p = out / "coco/objects.json"
    data = json.loads(p.read_text())
    data["annotations"][0]["area"] += 5
    data["annotations"][1]["id"] = data["annotations"][0]["id"]
    p.write_text(json.dumps(data))
    r = runner.invoke(app, ["validate", str(out)])
    assert r.exit_code == 1
    assert "area" in r.output and "duplicate" in r.output


def test_validate_not_a_dataset(tmp_path):
    r = runner.invoke(app, ["validate", str(tmp_path)])
    assert r.exit_code == 2 and "not a datagen output folder" in r.output
