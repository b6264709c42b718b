"""A wheel install (not editable) outside the checkout: the shipped specs, meshes and data
files travel inside the package, so `datagen render` and `validate` work from anywhere."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import sysconfig
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parent.parent


def test_a_wheel_installed_outside_the_checkout_renders_and_validates(tmp_path):
    import shutil

    # built from a copy of the sources: setuptools' build/ cache in the checkout could hold
    # files that no longer exist, and the wheel must be made of what is there now
    src = tmp_path / "src"
    shutil.copytree(REPO, src, ignore=shutil.ignore_patterns(
        ".venv", "outputs", "build", "*.egg-info", ".git", "__pycache__", ".*_cache"))
    whl = tmp_path / "whl"
    build = subprocess.run([sys.executable, "-m", "pip", "wheel", "-q", "--no-deps",
                            "--no-build-isolation", str(src), "-w", str(whl)],
                           capture_output=True, text=True)
    if build.returncode != 0:
        pytest.fail(f"pip wheel failed: {build.stderr[-2000:]}")
    (wheel,) = whl.glob("datagen-*.whl")
    venv = tmp_path / "venv"
    subprocess.run([sys.executable, "-m", "venv", str(venv)], check=True)
    py = venv / "bin" / "python"
    subprocess.run([str(py), "-m", "pip", "install", "-q", "--no-deps", "--no-index",
                    str(wheel)], check=True)
    # the dependencies come from the test environment (a plain path entry: its editable
    # datagen finder is not activated), datagen itself from the wheel
    site = subprocess.run([str(py), "-c", "import sysconfig; print(sysconfig.get_paths()"
                           "['purelib'])"], capture_output=True, text=True, check=True)
    (Path(site.stdout.strip()) / "deps.pth").write_text(sysconfig.get_paths()["purelib"] + "\n")
    # nothing may point the "wheel" run back at the checkout
    env = {k: v for k, v in os.environ.items()
           if not k.startswith("DATAGEN_") and k != "PYTHONPATH"}
    env["DATAGEN_CACHE"] = str(tmp_path / "cache")
    run = tmp_path / "elsewhere"
    run.mkdir()
    where = subprocess.run([str(py), "-c", "import datagen; print(datagen.__file__)"],
                           cwd=run, env=env, capture_output=True, text=True, check=True)
    assert Path(where.stdout.strip()).is_relative_to(venv)
    version = subprocess.run([str(venv / "bin" / "datagen"), "--version"], cwd=run, env=env,
                             capture_output=True, text=True, check=True)
    assert version.stdout.strip() == "datagen 0.1.0"
    res = subprocess.run([str(venv / "bin" / "datagen"), "render", "--scenes", "1", "--views",
                          "1", "--resolution", "160x120", "--out", "o",
                          "--refer"],
                         cwd=run, env=env, capture_output=True, text=True)
    assert res.returncode == 0, res.stderr[-2000:]
    res = subprocess.run([str(venv / "bin" / "datagen"), "validate", "o"], cwd=run, env=env,
                         capture_output=True, text=True)
    assert res.returncode == 0 and "checks passed" in res.stdout, res.stderr[-2000:]
    man = json.loads((run / "o" / "dataset.json").read_text())
    assert man["version"] == "0.1.0"
    assert man["counts"]["images"] == 1 and set(man["specs"]) == set(man["config"]["objects"])
    res = subprocess.run([str(venv / "bin" / "datagen"), "specs", "check"], cwd=run, env=env,
                         capture_output=True, text=True)
    assert res.returncode == 0, res.stdout[-2000:]
    assert (run / "o" / "refer" / "refs(unc).p").is_file()  # refer's templates shipped
    coco = json.loads((run / "o" / "coco" / "objects.json").read_text())
    (run / "p.json").write_text(json.dumps([{"image_id": a["image_id"], "object":
                                             a["category_id"], "T_cam": a["T_cam_obj"]}
                                            for a in coco["annotations"]]))
    res = subprocess.run([str(venv / "bin" / "datagen"), "eval", "poses", "o", "p.json"],
                         cwd=run, env=env, capture_output=True, text=True)
    assert res.returncode == 0 and "| **mean** |" in res.stdout, res.stderr[-2000:]


def test_every_package_of_the_source_tree_is_listed_for_the_wheel():
    """pyproject lists the packages by hand (the shipped data needs package-dir): a new
    folder under datagen/ that is not listed would be missing from every wheel install."""
    import tomllib

    root = Path(__file__).resolve().parents[1]
    listed = set(tomllib.loads((root / "pyproject.toml").read_text())["tool"]["setuptools"]
                 ["packages"])
    found = {".".join(p.parent.relative_to(root).parts)
             for p in (root / "datagen").rglob("__init__.py")}
    assert found - listed == set(), "add these to [tool.setuptools] packages"
