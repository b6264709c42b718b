"""End to end on shipped data: demo -> COCO/BOP -> validate, COCOeval, determinism, resume."""

from __future__ import annotations

import contextlib
import io
import json
import os
from pathlib import Path

import numpy as np
import pytest
from helpers import tree_digest
from pycocotools.coco import COCO

from datagen.jobs.demo import DemoConfig, run_demo
from datagen.jobs.validate import validate
from datagen.masks import decode_segmentation
from datagen.run.runner import share_cores, steady_rate

SMALL = dict(images=4, width=160, height=120, intrinsics=(160.0, 160.0, 79.5, 59.5))


@pytest.fixture(scope="module")
def demo_out(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("demo") / "ds"
    run_demo(DemoConfig(**SMALL), out, seed=3, workers=1)
    return out


def test_masks_agree_across_views(demo_out):
    objs = json.loads((demo_out / "coco/objects.json").read_text())
    parts = json.loads((demo_out / "coco/parts.json").read_text())
    assert objs["annotations"] and parts["annotations"]
    assert min(a["id"] for a in objs["annotations"]) == 1
    assert all(isinstance(a["segmentation"]["counts"], str) for a in objs["annotations"])
    # part label image agrees with the part masks of the COCO view
    rec = json.loads((demo_out / ".done/000000.json").read_text())
    import cv2
    lab = cv2.imread(str(demo_out / rec["files"]["part_label"]), cv2.IMREAD_UNCHANGED)
    checked = 0
    for gt, inst in enumerate(rec["instances"]):
        for p in inst["parts"]:
            if p["mask"] is None:
                continue
            m = decode_segmentation(p["mask"]["segmentation"], 120, 160)
            assert (lab[m] == 1000 * (gt + 1) + p["part_id"]).all()
            checked += 1
    assert checked >= 3  # the frame's visible parts were compared, not skipped


def test_depth_agrees_with_pose(demo_out):
    import cv2
    rec = json.loads((demo_out / ".done/000001.json").read_text())
    depth = cv2.imread(str(demo_out / rec["files"]["depth"]), cv2.IMREAD_UNCHANGED) * 0.1 / 1000
    checked = 0
    for inst in rec["instances"]:
        if inst["mask"] is None:
            continue
        m = decode_segmentation(inst["mask"]["segmentation"], 120, 160)
        if m.sum() > 20:
            z = np.asarray(inst["T_cam_obj"])[2, 3]
            assert abs(np.median(depth[m]) - z) < 0.2  # object surface near its centre depth
            checked += 1
    assert checked >= 2  # objects large enough to compare were there


def test_polygon_format_loads(tmp_path):
    out = tmp_path / "poly"
    run_demo(DemoConfig(**{**SMALL, "images": 2}), out, seed=1, mask_format="polygon")
    data = json.loads((out / "coco/parts.json").read_text())
    seg = data["annotations"][0]["segmentation"]
    assert isinstance(seg, list) and all(len(p) >= 6 for p in seg)
    assert validate(out).summary() == []
    with contextlib.redirect_stdout(io.StringIO()):
        COCO(str(out / "coco/parts.json"))


def test_labels_identical_for_any_worker_count_with_default_renderer(tmp_path, demo_out):
    run_demo(DemoConfig(**SMALL), tmp_path / "w2", seed=3, workers=2)
    a, b = tree_digest(tmp_path / "w2"), tree_digest(demo_out)
    assert a.keys() == b.keys()
    assert {k for k in a if a[k] != b[k]} <= {k for k in a if "/rgb/" in k}


def test_steady_rate_counts_only_while_every_worker_is_busy():
    # A starts at once and finishes an item every 1 s; B loads for 5 s, then every 2 s;
    # A runs out of items at 9 s. Both busy from 6 s (B's first) to 9 s: A's 7, 8, 9
    a, b = [1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0, 9.0], [6.0, 8.0, 10.0, 12.0]
    assert steady_rate([a, b]) == pytest.approx((3 + 1) / 3)  # 1/s + 0.5/s, sampled
    assert steady_rate([[0.0, 4.0, 6.0]]) == pytest.approx(2 / 6)
    assert steady_rate([a, [9.5]]) is None  # B finished its first after A's last
    assert steady_rate([]) is None


def test_share_cores_splits_llvmpipe_threads_and_keeps_a_user_setting(monkeypatch):
    monkeypatch.delenv("LP_NUM_THREADS", raising=False)
    monkeypatch.setattr("os.cpu_count", lambda: 8)
    share_cores(3)
    assert os.environ["LP_NUM_THREADS"] == "2"
    monkeypatch.setenv("LP_NUM_THREADS", "5")
    share_cores(16)
    assert os.environ["LP_NUM_THREADS"] == "5"


def test_a_render_process_runs_openblas_on_one_thread_with_the_same_products():
    from datagen.run.blas import blas_threads, one_blas_thread, set_blas_threads

    before = blas_threads()
    if before is None:
        pytest.skip("numpy's BLAS here is not OpenBLAS")
    rng = np.random.default_rng(0)
    d = rng.normal(size=(20000, 3)).astype(np.float32)
    R = np.linalg.qr(rng.normal(size=(3, 3)))[0].astype(np.float32)
    set_blas_threads(2)
    try:
        two = d @ R.T
        with one_blas_thread():
            assert blas_threads() == 1
            one = d @ R.T
        assert blas_threads() == 2  # restored
        share_cores(2)  # a pool worker's set-up
        assert blas_threads() == 1
    finally:
        set_blas_threads(before)
    assert one.tobytes() == two.tobytes()


def test_streams_are_named_children_of_the_item_seed():
    from datagen.run.seeds import Streams

    s = Streams(3, 7)
    a = s.rng("camera", 0).random(4)
    s.rng("noise", 0).random(1000)  # drawing from another stream changes nothing here
    assert (s.rng("camera", 0).random(4) == a).all()
    assert not (s.rng("camera", 1).random(4) == a).any()
    assert not (Streams(3, 8).rng("camera", 0).random(4) == a).any()
    assert not (Streams(4, 7).rng("camera", 0).random(4) == a).any()
    assert s.entropy == [3, 7]
    # a child of SeedSequence([seed, index]) in the SeedSequence.spawn sense
    assert s.seed_sequence("camera", 0).entropy == np.random.SeedSequence([3, 7]).entropy


def test_resume_removes_temp_files_of_a_killed_run_and_files_honour_the_umask(tmp_path):
    """A kill between writing a temporary file and renaming it leaves `.tmp-*` behind; the
    resumed run removes it. Written files get the umask's mode (mkstemp alone gives 0600)."""
    from datagen.paths import FILE_MODE, TMP_PREFIX

    cfg = DemoConfig(**{**SMALL, "images": 2, "renderer": "tiny"})
    run_demo(cfg, tmp_path / "ref", seed=1)
    out = tmp_path / "ds"
    run_demo(cfg, out, seed=1)
    (out / "dataset.json").unlink()
    (out / ".done/000001.json").unlink()
    stale = out / "train/000000/rgb" / f"{TMP_PREFIX}abc123"
    stale.write_bytes(b"half an image")
    run_demo(cfg, out, seed=1, resume=True)
    assert not stale.exists()
    assert tree_digest(out) == tree_digest(tmp_path / "ref")
    assert all(p.stat().st_mode & 0o777 == FILE_MODE for p in out.rglob("*") if p.is_file())
    assert FILE_MODE & 0o044  # readable by the group and others under the usual umask 022
