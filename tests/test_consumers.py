"""Our outputs in the consumers users train and evaluate with, where they are installed here:
bop_toolkit (tests/bop_toolkit_check.py, run under the Python named by BOP_TOOLKIT_PYTHON,
or this one when it imports bop_toolkit_lib). FiftyOne and torchvision on the output of
every command are in test_contract.py; pycocotools everywhere."""

from __future__ import annotations

import json
import os
import subprocess
from pathlib import Path

import pytest
from helpers import consumer_python

from datagen.jobs.render import run_render
from datagen.jobs.validate import validate
from datagen.scene.config import RenderConfig

HERE = Path(__file__).parent


@pytest.mark.parametrize("delta", [None, 15.0])
def test_bop_toolkit_reads_the_render_tree_and_recomputes_its_gt_info(tmp_path, delta):
    py = consumer_python("BOP_TOOLKIT_PYTHON", "bop_toolkit_lib.rendering.renderer_vispy")
    if py is None:
        pytest.skip("bop_toolkit is not installed (set BOP_TOOLKIT_PYTHON to a Python that "
                    "has it)")
    out = tmp_path / "ds"
    run_render(RenderConfig(scenes=2, views=3, width=320, height=240,
                            bop_targets=True, bop_visib_delta=delta), out, seed=3)
    assert validate(out).summary() == []
    args = [py, str(HERE / "bop_toolkit_check.py"), str(out)]
    if delta is not None:
        args += ["--delta", str(delta)]
    res = subprocess.run(args, capture_output=True, text=True,
                         env={**os.environ, "EGL_PLATFORM": "surfaceless"})
    assert res.returncode == 0, res.stderr[-3000:]
    stats = json.loads(res.stdout.strip().splitlines()[-1])
    assert stats["instances"] > 10 and stats["targets"] > 0
    assert stats["outside_instances"] > 0  # objects cut by the border are in the check


def test_contiguous_ids_number_object_categories_densely_and_keep_the_spec_id(tmp_path):
    from helpers import gt_as_detections_ap
    from typer.testing import CliRunner

    from datagen.cli import app

    out = tmp_path / "ds"
    res = CliRunner().invoke(app, ["render", "--out", str(out), "--scenes", "2", "--views",
                                   "1", "--resolution", "160x120",
                                   "--contiguous-ids"])
    assert res.exit_code == 0, res.output
    data = json.loads((out / "coco/objects.json").read_text())
    cats = data["categories"]
    assert [c["id"] for c in cats] == list(range(1, len(cats) + 1))
    assert [c["object_id"] for c in cats] == [101, 102, 103, 104, 105]
    spec_of = {c["id"]: c["object_id"] for c in cats}
    gt = json.loads((out / "train_pbr/000000/scene_gt.json").read_text())
    for a in data["annotations"]:
        im = next(i for i in data["images"] if i["id"] == a["image_id"])
        if im["scene_id"] == 0:
            assert gt[str(im["im_id"])][a["gt_index"]]["obj_id"] == spec_of[a["category_id"]]
    assert validate(out).summary() == []
    assert gt_as_detections_ap(out / "coco/objects.json") == pytest.approx(1.0)


def _refer_python() -> str | None:
    """The Python named by REFER_PYTHON when refer.py (lichengunc/refer) is on its path."""
    py = os.environ.get("REFER_PYTHON")
    if not py:
        return None
    ok = subprocess.run([py, "-c", "import importlib.util, sys; "
                         "sys.exit(importlib.util.find_spec('refer') is None)"],
                        capture_output=True)
    return py if ok.returncode == 0 else None


def test_the_real_refer_py_loads_every_ref_of_a_render_and_a_parts_from_poses_output(
        tmp_path):
    """refer.py's REFER and getMask on every object and part ref of a render and of a
    parts-from-poses output: each mask the size of its image, its pixels the annotation's
    area (refer.py reads segmentation[0]: the RLE must come in a list)."""
    py = _refer_python()
    if py is None:
        pytest.skip("refer.py is not installed (set REFER_PYTHON to a Python that has "
                    "lichengunc/refer's refer.py on its path)")
    from typer.testing import CliRunner

    from datagen.cli import app
    from datagen.jobs.sample_dataset import make_sample

    runner = CliRunner()
    render = tmp_path / "render"
    res = runner.invoke(app, ["render", "--out", str(render), "--scenes", "4", "--views", "2",
                              "--resolution", "320x240", "--refer"])
    assert res.exit_code == 0, res.output
    make_sample(tmp_path / "ycbv", "ycbv", scenes=2, frames_per_scene=2, seed=1,
                renderer="tiny")
    pfp = tmp_path / "pfp"
    res = runner.invoke(app, ["parts-from-poses", str(tmp_path / "ycbv"), "--out", str(pfp)])
    assert res.exit_code == 0, res.output
    res = runner.invoke(app, ["refer", str(pfp)])
    assert res.exit_code == 0, res.output
    roots = [r / "refer" / sub for r in (render, pfp) for sub in ("", "refcoco_parts")]
    res = subprocess.run([py, str(HERE / "refer_check.py"), *map(str, roots)],
                         capture_output=True, text=True)
    assert res.returncode == 0, res.stderr[-3000:]
    stats = json.loads(res.stdout.strip().splitlines()[-1])
    written = sum(json.loads((r / "refer/manifest.json").read_text())["refs"] +
                  json.loads((r / "refer/manifest.json").read_text())["part_refs"]
                  for r in (render, pfp))
    assert stats["refs"] == written > 20
    assert stats["masks_equal_area"] == stats["refs"] and stats["empty"] == 0
