"""The run contract, for every dataset command: the output validates and its ground truth
scores AP 1 as detections; it is byte-identical for 1 and 2 workers, after SIGKILL + --resume,
and when Ray runs (part of) it, resuming a local run across backends.

Every run writes to `ds` in its own working folder, so the recorded command line (part of
the data) is the same for all of them.
"""

from __future__ import annotations

import json
import shutil
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest
from helpers import (
    consumer_python,
    fiftyone_detections,
    gt_as_detections_ap,
    kill_and_resume,
    make_set,
    tree_digest,
)
from typer.testing import CliRunner

from datagen.cli import app
from datagen.jobs.sample_dataset import make_sample
from datagen.jobs.validate import validate

runner = CliRunner()

#: command -> (arguments, given the source paths; items after which the run is killed)
CASES: dict[str, tuple[Callable[[dict], list[str]], int]] = {
    "demo": (lambda s: ["demo", "--out", "ds", "--images", "8", "--resolution", "160x120",
                        "--renderer", "tiny", "--seed", "5"], 3),
    "render": (lambda s: ["render", "--out", "ds", "--scenes", "5", "--views", "1",
                          "--resolution", "160x120", "--seed", "2",
                          "--formats", "coco,bop,usd"], 2),
    "parts-from-poses": (lambda s: ["parts-from-poses", s["ycbv"], "--out", "ds",
                                    "--renderer", "tiny", "--ycbv-compat"], 3),
    "transmixup": (lambda s: ["transmixup", s["coco"], "--shots", "3", "--num-images", "300",
                              "--out", "ds"], 40),
}


@pytest.fixture(scope="module")
def sources(tmp_path_factory) -> dict:
    root = tmp_path_factory.mktemp("sources")
    make_sample(root / "ycbv", "ycbv", scenes=2, frames_per_scene=3, seed=4, renderer="tiny")
    return {"ycbv": str(root / "ycbv"), "coco": str(make_set(root / "coco"))}


def invoke(args: list[str], cwd: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    cwd.mkdir(parents=True, exist_ok=True)
    monkeypatch.chdir(cwd)
    res = runner.invoke(app, args)
    assert res.exit_code == 0, res.output
    return cwd / "ds"


@pytest.fixture(scope="module")
def reference(sources, tmp_path_factory) -> Callable[[str], Path]:
    """The 1-worker output of each command, made once."""
    made: dict[str, Path] = {}

    def get(name: str) -> Path:
        if name not in made:
            with pytest.MonkeyPatch.context() as mp:
                made[name] = invoke(CASES[name][0](sources) + ["--workers", "1"],
                                    tmp_path_factory.mktemp(f"ref-{name}"), mp)
        return made[name]

    return get


@pytest.mark.parametrize("name", sorted(CASES))
def test_output_validates_and_scores_ap_one(name, reference):
    out = reference(name)
    rep = validate(out)
    assert rep.summary() == [] and rep.checked > 50
    views = sorted((out / "coco").glob("*.json"))
    assert views
    for view in views:
        assert gt_as_detections_ap(view) == pytest.approx(1.0), view.name


@pytest.mark.parametrize("name", sorted(CASES))
def test_identical_for_any_worker_count(name, sources, reference, tmp_path, monkeypatch):
    out = invoke(CASES[name][0](sources) + ["-j", "2"], tmp_path, monkeypatch)
    assert tree_digest(out) == tree_digest(reference(name))


@pytest.mark.parametrize("name", sorted(CASES))
def test_identical_after_sigkill_and_resume(name, sources, reference, tmp_path, monkeypatch):
    args, after = CASES[name]
    monkeypatch.chdir(tmp_path)
    kill_and_resume(args(sources), tmp_path / "ds", after)
    assert tree_digest(tmp_path / "ds") == tree_digest(reference(name))


@pytest.fixture(scope="module")
def ray_session():
    ray = pytest.importorskip("ray", reason="Ray is not installed (pip install 'datagen[ray]')")
    import os

    from datagen.run.ray_backend import init_ray

    env = {"LP_NUM_THREADS": "1", "DATAGEN_CACHE": os.environ["DATAGEN_CACHE"]}
    init_ray(ray, num_cpus=2, include_dashboard=False, log_to_driver=False,
             configure_logging=False, runtime_env={"env_vars": env})
    yield ray
    ray.shutdown()


@pytest.mark.parametrize("name", sorted(CASES))
def test_ray_resumes_a_local_run_with_identical_output(name, sources, reference, ray_session,
                                                      tmp_path, monkeypatch):
    """Half of a local run's items are lost (as after a kill); Ray does them with --resume."""
    ref = reference(name)
    out = tmp_path / "ds"
    shutil.copytree(ref, out)
    (out / "dataset.json").unlink()
    shutil.rmtree(out / "coco")
    done = sorted((out / ".done").glob("0*.json"))
    for p in done[1::2]:
        p.unlink()
    invoke(CASES[name][0](sources) + ["--backend", "ray", "--resume"], tmp_path, monkeypatch)
    assert tree_digest(out) == tree_digest(ref)
    man = json.loads((out / "dataset.json").read_text())
    assert "--backend" not in man["command"]


@pytest.mark.parametrize("name", sorted(CASES))
def test_coco_keys_fit_fiftyone_and_every_file_name_opens_from_the_output(name, reference):
    """Where fiftyone is installed, its COCO parser takes every annotation; where it is not
    (the dev extra does not install it: its database needs a download), only the annotation
    keys are checked against the names FiftyOne reserves (a list copied from fiftyone
    1.22.1; tests/fiftyone_check.py under FIFTYONE_PYTHON runs the real parser). Every
    `file_name` opens from OUT, as torchvision's CocoDetection(root=OUT) joins it."""
    import cv2

    out = reference(name)
    for view in sorted((out / "coco").glob("*.json")):
        data = json.loads(view.read_text())
        assert fiftyone_detections(view) == len(data["annotations"]) > 0, view.name
        for im in data["images"]:
            img = cv2.imread(str(out / im["file_name"]), cv2.IMREAD_UNCHANGED)
            assert img is not None and img.shape[:2] == (im["height"], im["width"])


@pytest.mark.parametrize("name", sorted(CASES))
def test_show_draws_every_view_of_every_output(name, reference, tmp_path):
    """`datagen show` on each view: the picture is the image plus a legend, tinted exactly
    where the image's masks are, with axes drawn where poses exist."""
    import cv2

    from datagen.masks import decode_segmentation

    out = reference(name)
    for view in sorted(p.stem for p in (out / "coco").glob("*.json")):
        data = json.loads((out / "coco" / f"{view}.json").read_text())
        im = next(i for i in data["images"]
                  if any(a["image_id"] == i["id"] for a in data["annotations"]))
        png = tmp_path / f"{view}.png"
        poses = view in ("objects", "parts") and "cam_K" in im
        res = runner.invoke(app, ["show", str(out), "--image", str(im["id"]), "--view", view,
                                  "--out", str(png), *(["--poses"] if poses else [])])
        assert res.exit_code == 0, res.output
        pic = cv2.imread(str(png))
        h, w = im["height"], im["width"]
        # the legend panel: 220 px, wider (to 420) where a name needs it (text widths
        # differ between OpenCV versions)
        assert pic.shape[0] >= h and 220 <= pic.shape[1] - w <= 420
        rgb = cv2.imread(str(out / im["file_name"]))
        changed = (pic[:h, :w].astype(int) - rgb).any(axis=2)
        masks = np.zeros((h, w), bool)
        for a in data["annotations"]:
            if a["image_id"] == im["id"]:
                masks |= decode_segmentation(a["segmentation"], h, w)
        assert changed[masks].mean() > 0.9  # tinted where the masks are
        assert changed[~masks].mean() < 0.2  # only outlines, boxes and axes elsewhere
    res = runner.invoke(app, ["show", str(out), "--image", "999999", "--out",
                              str(tmp_path / "x.png")])
    assert res.exit_code == 2 and "no such image id" in res.output
    if (out / "coco/affordances.json").is_file():  # affordances have no poses, not no cam_K
        res = runner.invoke(app, ["show", str(out), "--view", "affordances", "--poses",
                                  "--out", str(tmp_path / "x.png")])
        assert res.exit_code == 2 and "affordances view has no poses" in res.output
        assert "cam_K" not in res.output and not (tmp_path / "x.png").exists()


#: consumer check scripts in tests/: (script, environment variable naming a Python that has
#: the consumer, the module it needs); each skips where the consumer is not installed
CONSUMERS = {"torchvision": ("torchvision_check.py", "TORCHVISION_PYTHON", "torchvision"),
             "fiftyone": ("fiftyone_check.py", "FIFTYONE_PYTHON", "fiftyone.utils.coco")}


@pytest.mark.parametrize("consumer", sorted(CONSUMERS))
@pytest.mark.parametrize("name", sorted(CASES))
def test_every_view_loads_in_the_consumer(name, consumer, reference):
    import subprocess

    script, env, module = CONSUMERS[consumer]
    py = consumer_python(env, module)
    if py is None:
        pytest.skip(f"{consumer} is not installed (set {env} to a Python that has it)")
    out = reference(name)
    res = subprocess.run([py, str(Path(__file__).parent / script), str(out)],
                         capture_output=True, text=True)
    assert res.returncode == 0, res.stderr[-3000:]
    assert len([ln for ln in res.stdout.splitlines() if ".json:" in ln]) == \
        len(list((out / "coco").glob("*.json")))
