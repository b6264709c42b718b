"""CLI adapter tests (typer CliRunner): exit codes, one-line errors, nothing half-written."""

from __future__ import annotations

import json

import pytest
from typer.testing import CliRunner

from datagen import __version__
from datagen.cli import app
from datagen.errors import InputError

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
    # the legend is never cut at the right edge: a white margin beside its longest line
    import cv2

    img = cv2.imread(str(out))
    legend = img[96 * 2:]
    assert (legend[:, -6:] == 255).all() and (legend < 128).any()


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
    # not a datagen run: --resume would be refused too, so only --overwrite is suggested
    assert r.exit_code == 2 and "--overwrite" in r.output and "--resume" not in r.output
    assert (out / "x").read_text() == "keep"


def test_the_same_command_again_over_its_finished_run_is_a_no_op(tmp_path):
    """The README's commands can be run twice: an identical, finished command does nothing
    (exit 0, files untouched); a different command, or the same over an unfinished run,
    is still refused."""
    out = tmp_path / "o"
    args = ["demo", "--out", str(out), "--images", "1", "--resolution", "64x48"]
    assert runner.invoke(app, args).exit_code == 0
    files = {p: p.stat().st_mtime_ns for p in out.rglob("*") if p.is_file()}
    r = runner.invoke(app, args)
    assert r.exit_code == 0 and "is complete; nothing to do" in r.output, r.output
    assert {p: p.stat().st_mtime_ns for p in out.rglob("*") if p.is_file()} == files
    r = runner.invoke(app, [*args[:-2], "--resolution", "64x64"])
    line = " ".join(r.output.split())  # the refusal names what differs
    assert r.exit_code == 2 and "demo.height 48 -> 64" in line, r.output
    (out / ".done/complete").unlink()  # as a killed run leaves it: only --resume continues
    r = runner.invoke(app, args)
    assert r.exit_code == 2 and "unfinished run" in r.output and "--resume" in r.output
    assert runner.invoke(app, [*args, "--resume"]).exit_code == 0
    assert "nothing to do" in runner.invoke(app, args).output


def test_a_finished_run_made_with_other_library_versions_says_so(tmp_path):
    """dataset.json records the versions of the libraries that shape the bytes; the same
    command again under other versions is still a no-op, but names what differs."""
    from datagen.versions import library_versions

    out = tmp_path / "o"
    args = ["demo", "--out", str(out), "--images", "1", "--resolution", "64x48"]
    assert runner.invoke(app, args).exit_code == 0
    man = json.loads((out / "dataset.json").read_text())
    assert man["libraries"] == library_versions()
    assert set(man["libraries"]) >= {"numpy", "open3d", "pybullet", "opencv-python-headless",
                                     "trimesh"} and man["libraries"]["numpy"]
    r = runner.invoke(app, args)
    assert r.exit_code == 0 and "other library versions" not in r.output, r.output
    man["libraries"]["numpy"] = "1.0.0"
    man["libraries"]["trimesh"] = None
    (out / "dataset.json").write_text(json.dumps(man))
    r = runner.invoke(app, args)
    assert r.exit_code == 0 and "is complete; nothing to do" in r.output, r.output
    line = " ".join(r.output.split())
    assert f"numpy 1.0.0 -> {library_versions()['numpy']}" in line
    assert "trimesh absent -> " in line and "--overwrite" in line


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
    (tmp_path / ".done").mkdir()  # a run stopped before its COCO files were written
    r = runner.invoke(app, ["validate", str(tmp_path)])
    assert r.exit_code == 2 and "an unfinished run" in r.output and "--resume" in r.output


def test_render_help_shows_defaults_and_the_config_only_keys():
    r = runner.invoke(app, ["render", "--help"], env={"COLUMNS": "240"})
    assert r.exit_code == 0
    text = " ".join(r.output.replace("│", " ").split())
    for shown in ("Scenes (physics drops).", "[default: (4)]", "[default: (640x480)]",
                  "[default: (realsense)]", "[default: (coco,bop)]"):
        assert shown in text, shown
    for key in ("specs", "image_format", "dr_lights", "support"):  # (models: --models)
        assert f"{key} = " in text, key
    assert "image_format = jpg" in text and "dr_lights = 2" in text


def test_an_unknown_config_key_names_the_closest_valid_one(tmp_path):
    cfg = tmp_path / "c.yaml"
    cfg.write_text("objets: [mallet]\n")
    r = runner.invoke(app, ["render", "--config", str(cfg), "--out", str(tmp_path / "o")])
    assert r.exit_code == 2
    lines = [ln for ln in r.output.splitlines() if ln.strip()]
    assert len(lines) == 1 and "did you mean `objects`?" in lines[0], r.output
    cfg.write_text("camera: {yaw: [0, 90]}\n")
    r = runner.invoke(app, ["render", "--config", str(cfg), "--out", str(tmp_path / "o")])
    assert "camera.yaw: unknown key; did you mean `yaw_deg`?" in r.output


def test_results_go_to_stdout_unwrapped_logs_to_stderr_and_v_works_after_the_command(
        tmp_path):
    import subprocess
    import sys

    out = tmp_path / ("a-long-folder-name-" * 4) / "ds"
    r = subprocess.run([sys.executable, "-m", "datagen", "demo", "--images", "1",
                        "--resolution", "96x72", "--renderer", "tiny", "--out", str(out), "-v"],
                       capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    lines = r.stdout.splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"wrote {out}: 1 images"), r.stdout
    assert "DEBUG" in r.stderr  # -v after the command turned on debug logs
    r = subprocess.run([sys.executable, "-m", "datagen", "validate", str(out)],
                       capture_output=True, text=True)
    assert r.returncode == 0 and r.stdout.startswith(f"{out}: all ") and not r.stderr


def test_shots_beyond_the_annotated_images_say_so(tmp_path):
    import subprocess
    import sys

    from helpers import make_set

    coco = make_set(tmp_path / "src", n_images=3)
    for cmd in (["transmixup", str(coco), "--shots", "5", "--num-images", "2", "--out",
                 str(tmp_path / "o")],
                ["templates", str(coco), "--shots", "5", "--out", str(tmp_path / "t")]):
        r = subprocess.run([sys.executable, "-m", "datagen", *cmd], capture_output=True,
                           text=True)
        assert r.returncode == 0, r.stderr
        assert "--shots 5:" in r.stderr and "has only 3 annotated images" in r.stderr
        assert "using all 3" in " ".join(r.stderr.split()), r.stderr


def test_overwrite_replaces_a_non_empty_out_and_refuses_the_working_folder(tmp_path,
                                                                          monkeypatch):
    out = tmp_path / "ds"
    out.mkdir()
    (out / "old.txt").write_text("something else")
    args = ["demo", "--images", "1", "--resolution", "96x72", "--renderer", "tiny", "--out",
            str(out)]
    r = runner.invoke(app, args)
    assert r.exit_code == 2 and "--overwrite" in r.output
    r = runner.invoke(app, [*args, "--overwrite"])  # a folder of other files is never deleted
    assert r.exit_code == 2 and "replaces only a folder datagen wrote" in r.output
    assert (out / "old.txt").read_text() == "something else"
    (out / "old.txt").unlink()
    assert runner.invoke(app, args).exit_code == 0
    (out / "old.txt").write_text("something else")  # datagen's output, a file added
    r = runner.invoke(app, [*args, "--overwrite"])
    assert r.exit_code == 0, r.output
    assert not (out / "old.txt").exists() and (out / "dataset.json").exists()
    r = runner.invoke(app, [*args, "--overwrite", "--resume"])
    assert r.exit_code == 2 and "pass one of them" in r.output
    monkeypatch.chdir(out)
    r = runner.invoke(app, [*args[:-1], ".", "--overwrite"])
    assert r.exit_code == 2 and "refuses to delete" in r.output
    assert (out / "dataset.json").exists()


def test_the_render_defaults_the_cli_shows_are_render_configs():
    """datagen/data/render_defaults.json (read by the CLI instead of importing RenderConfig)
    holds RenderConfig's defaults; after a change, `python -m datagen.scene.config`."""
    from importlib.resources import files

    from datagen.scene.config import RenderConfig

    shipped = json.loads(files("datagen.data").joinpath("render_defaults.json").read_text())
    assert shipped == RenderConfig().model_dump(mode="json")


def test_sample_dataset_and_report_replace_a_non_empty_out_only_with_overwrite(tmp_path):
    data, card = tmp_path / "d", tmp_path / "card"
    args = ["sample-dataset", str(data), "--scenes", "1", "--frames", "1"]
    assert runner.invoke(app, args).exit_code == 0
    r = runner.invoke(app, [*args[:-1], "2"])
    assert r.exit_code == 2 and "--overwrite" in r.output, r.output
    assert len(list((data / "data/0000").glob("*-color.png"))) == 1
    r = runner.invoke(app, [*args[:-1], "2", "--overwrite"])
    assert r.exit_code == 0, r.output
    assert len(list((data / "data/0000").glob("*-color.png"))) == 2
    demo = tmp_path / "demo"
    assert runner.invoke(app, ["demo", "--out", str(demo), "--images", "1", "--resolution",
                               "64x48"]).exit_code == 0
    card.mkdir()
    (card / "old.txt").write_text("x")
    r = runner.invoke(app, ["report", str(demo), "--out", str(card)])
    assert r.exit_code == 2 and "--overwrite" in r.output and (card / "old.txt").exists()
    r = runner.invoke(app, ["report", str(demo), "--out", str(card), "--overwrite"])
    assert r.exit_code == 2 and "replaces only a folder datagen wrote" in r.output
    (card / "old.txt").unlink()
    assert runner.invoke(app, ["report", str(demo), "--out", str(card)]).exit_code == 0
    (card / "old.txt").write_text("x")  # an earlier card (it has .datagen), a file added
    r = runner.invoke(app, ["report", str(demo), "--out", str(card), "--overwrite"])
    assert r.exit_code == 0, r.output
    assert (card / "index.html").is_file() and not (card / "old.txt").exists()


def test_overwrite_never_deletes_a_dataset_datagen_did_not_write(tmp_path):
    """sample-dataset DATASET --overwrite replaced a real YCB-Video dataset named as its
    --out by mistake: a non-empty folder without datagen's marks is refused, untouched."""
    real = tmp_path / "ycbv"
    assert runner.invoke(app, ["sample-dataset", str(real), "--scenes", "1", "--frames",
                               "1"]).exit_code == 0
    (real / ".datagen").unlink()  # as a dataset from elsewhere: no mark of datagen's
    before = sorted(p.relative_to(real) for p in real.rglob("*"))
    for cmd in (["sample-dataset", str(real), "--frames", "2"],
                ["demo", "--out", str(real), "--images", "1", "--resolution", "64x48"]):
        r = runner.invoke(app, [*cmd, "--overwrite"])
        assert r.exit_code == 2 and "replaces only a folder datagen wrote" in r.output, r.output
    assert sorted(p.relative_to(real) for p in real.rglob("*")) == before


def test_every_render_option_is_mapped_to_its_config_key_in_one_table():
    """render's options reach RenderConfig through RENDER_OPTIONS only: each option of the
    command is in it (or is about running, not about the scenes), and each key it names is
    a RenderConfig key."""
    import inspect

    from datagen.cli.synthetic import RENDER_OPTIONS, _render_overrides, render
    from datagen.scene.config import RenderConfig

    running = {"ctx", "config", "seed", "out", "workers", "resume", "overwrite", "backend",
               "ray_address", "mask_format", "refer", "verbose"}
    params = set(inspect.signature(render).parameters)
    assert params - running == set(RENDER_OPTIONS)
    fields = RenderConfig.model_fields
    for key, _ in RENDER_OPTIONS.values():
        for k in key if isinstance(key, tuple) else (key,):
            top, _, sub = k.partition(".")
            assert top in fields, k
            if sub:
                assert sub in fields[top].annotation.model_fields, k  # type: ignore[union-attr]
    over = _render_overrides({"resolution": "64x48", "no_shadows": True, "samples": 4,
                              "objects": "mallet", "scenes": None, "sensor_effects": None})
    assert over == {"width": 64, "height": 48, "shadows": False, "cycles": {"samples": 4},
                    "objects": ["mallet"]}


def test_an_output_named_near_the_longest_file_name_is_staged(tmp_path):
    """A staging folder is named after its output: an output name of 240 bytes (120 é) had
    overflowed the 255 a file name may have (`File name too long`)."""
    from datagen.outdir import staged_folder

    out = tmp_path / ("é" * 120)
    with staged_folder(out) as tmp:
        (tmp / "a.txt").write_text("x")
    assert (out / "a.txt").read_text() == "x"
    assert [p.name for p in tmp_path.iterdir()] == [out.name]


def test_overwrite_of_a_parent_named_with_dotdot_is_refused(tmp_path):
    """`--out real/run/.. --overwrite`, run a datagen output: the folder `..` names is
    `real`, not datagen's, and it was emptied with the user's files in it. An --out ending in
    '..' is refused, and the --overwrite rule looks at the folder itself (resolved)."""
    from datagen.outdir import check_replaceable

    real = tmp_path / "real"
    real.mkdir()
    (real / "keep.txt").write_text("precious")
    demo = ["demo", "--images", "1", "--resolution", "64x48", "--renderer", "tiny"]
    assert runner.invoke(app, [*demo, "--out", str(real / "run")]).exit_code == 0
    for cmd in (demo, ["sample-dataset"]):
        args = [*cmd, str(real / "run" / "..")] if cmd == ["sample-dataset"] else \
            [*cmd, "--out", str(real / "run" / "..")]
        r = runner.invoke(app, [*args, "--overwrite"])
        assert r.exit_code == 2 and "ends in '..'" in r.output, r.output
    assert (real / "keep.txt").read_text() == "precious" and (real / "run/dataset.json").exists()
    (real / "run" / "sub").mkdir()
    (real / "run" / "sub" / "a.txt").write_text("x")
    check_replaceable(real / "run" / "sub")  # a folder inside datagen's output
    link = tmp_path / "via"
    link.symlink_to(real / "run" / "sub")
    with pytest.raises(InputError, match="replaces only a folder datagen wrote"):
        check_replaceable(link / ".." / "..")  # resolved: `real`, not datagen's
