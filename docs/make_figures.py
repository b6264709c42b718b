"""Regenerate the pictures in docs/ from a demo dataset and a parts-from-poses run. Every
mask overlay is drawn by `datagen show` (datagen.io.overlay.render_image).

    .venv/bin/datagen demo --out outputs/demo && .venv/bin/python docs/make_figures.py outputs/demo
    .venv/bin/datagen sample-dataset outputs/sample-ycbv
    .venv/bin/datagen parts-from-poses outputs/sample-ycbv --out outputs/sample-ycbv-parts
    .venv/bin/python docs/make_figures.py --pfp outputs/sample-ycbv outputs/sample-ycbv-parts
    .venv/bin/python docs/make_figures.py --render     # PR/DR examples, pairs, lights, noise
    .venv/bin/python docs/make_figures.py --pairs      # only the pair figure
    .venv/bin/datagen transmixup ../shared/data/cleargrasp_coco/annotations.json --shots 3 \
        --num-images 200 --out outputs/transmixup
    .venv/bin/python docs/make_figures.py --transmixup ../shared/data/cleargrasp_coco \
        outputs/transmixup
    .venv/bin/datagen sample-dataset outputs/sample-capture --layout capture
    .venv/bin/datagen label-icp outputs/sample-capture --objects mallet,spatula,screwdriver \
        --global --out outputs/capture-icp
    .venv/bin/datagen parts-from-poses outputs/capture-icp --out outputs/capture-parts
    .venv/bin/python docs/make_figures.py --label-icp outputs/capture-icp outputs/capture-parts
    .venv/bin/datagen render --preset dr --scenes 4 --views 2 --out outputs/render-refer --refer
    .venv/bin/python docs/make_figures.py --refer outputs/render-refer
    .venv/bin/python docs/make_figures.py --content   # furniture and clutter (YCB-Video meshes)
    # sim2real: real predictions before (older checkout on PYTHONPATH) and after
    PYTHONPATH=../before .venv/bin/python bench/sim2real.py --figure /tmp/before.png
    .venv/bin/python bench/sim2real.py --set depth_noise=xtion --figure /tmp/after.png
    .venv/bin/python docs/make_figures.py --sim2real /tmp/before.png /tmp/after.png
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import cv2
import numpy as np

from datagen.io.overlay import render_image
from datagen.viz import grid

DOCS = Path(__file__).resolve().parent


def main(root: Path) -> None:
    views = {v: json.loads((root / f"coco/{v}.json").read_text())
             for v in ("objects", "parts", "affordances")}
    rows = []
    for image in views["objects"]["images"][:2]:
        rgb = cv2.imread(str(root / image["file_name"]))[..., ::-1]
        rows.append([rgb] + [render_image(root, image["id"], v, legend=False) for v in views])
    tiles = [cv2.resize(t, (400, 300), interpolation=cv2.INTER_AREA) for r in rows for t in r]
    for k, title in enumerate(["RGB", "objects.json", "parts.json", "affordances.json"]):
        cv2.putText(tiles[k], title, (8, 22), cv2.FONT_HERSHEY_SIMPLEX, 0.6, (0, 0, 0), 2)
    out = DOCS / "images" / "demo_overlay.png"
    out.parent.mkdir(exist_ok=True)
    cv2.imwrite(str(out), grid(tiles, 4)[..., ::-1])
    rec = json.loads((root / ".done/000000.json").read_text())
    depth = cv2.imread(str(root / rec["files"]["depth"]), cv2.IMREAD_UNCHANGED).astype(float)
    aff = cv2.imread(str(root / rec["files"]["affordance_label"]), cv2.IMREAD_UNCHANGED)
    part = cv2.imread(str(root / rec["files"]["part_label"]), cv2.IMREAD_UNCHANGED)
    d = np.where(depth > 0, 255 - 255 * (depth - depth[depth > 0].min()) /
                 max(np.ptp(depth[depth > 0]), 1), 0).astype(np.uint8)
    tiles = [cv2.applyColorMap(d, cv2.COLORMAP_VIRIDIS)[..., ::-1],
             cv2.applyColorMap((aff * 25).astype(np.uint8), cv2.COLORMAP_JET)[..., ::-1],
             cv2.applyColorMap(((part % 1000) * 60 + (part // 1000) * 37 % 255).astype(np.uint8),
                               cv2.COLORMAP_HSV)[..., ::-1]]
    tiles = [np.where((depth > 0)[..., None], t, 255).astype(np.uint8) for t in tiles]
    tiles = [cv2.resize(t, (400, 300), interpolation=cv2.INTER_NEAREST) for t in tiles]
    for t, title in zip(tiles, ["depth/", "affordance_label/", "part_label/"], strict=True):
        cv2.putText(t, title, (8, 22), cv2.FONT_HERSHEY_SIMPLEX, 0.6, (0, 0, 0), 2)
    cv2.imwrite(str(DOCS / "images" / "label_images.png"), grid(tiles, 3)[..., ::-1])


def parts_from_poses(dataset: Path, root: Path) -> None:
    """RGB | the dataset's label.png | parts.json | affordances.json, two frames."""
    views = {v: json.loads((root / f"coco/{v}.json").read_text())
             for v in ("parts", "affordances")}
    tiles = []
    for image in views["parts"]["images"][:2]:
        rgb = cv2.imread(str(dataset / image["file_name"]))[..., ::-1]
        label = cv2.imread(str(dataset / image["file_name"].replace("-color", "-label")),
                           cv2.IMREAD_UNCHANGED)
        lab = cv2.applyColorMap((label * 70 % 255).astype(np.uint8), cv2.COLORMAP_JET)[..., ::-1]
        lab = np.where((label > 0)[..., None], lab, 255).astype(np.uint8)
        tiles += [rgb, lab] + [render_image(root, image["id"], v, legend=False)
                              for v in views]
    tiles = [cv2.resize(t, (400, 300), interpolation=cv2.INTER_AREA) for t in tiles]
    for k, title in enumerate(["RGB", "dataset -label.png", "parts.json", "affordances.json"]):
        cv2.putText(tiles[k], title, (8, 22), cv2.FONT_HERSHEY_SIMPLEX, 0.6, (0, 0, 0), 2)
    cv2.imwrite(str(DOCS / "images" / "parts_from_poses.png"), grid(tiles, 4)[..., ::-1])


def render_figures() -> None:
    """PR and DR examples with part overlays; one vs three DR lights; depth noise models."""
    import shutil
    import tempfile

    from datagen.geometry.se3 import inv_T
    from datagen.jobs.render import run_render
    from datagen.scene import depth_noise
    from datagen.scene.cameras import sample_camera
    from datagen.scene.config import RenderConfig
    from datagen.scene.lights import dr_lighting
    from datagen.scene.world import setup, shade_scene

    tmp = Path(tempfile.mkdtemp())
    out = tmp / "render"
    run_render(RenderConfig(scenes=4, views=2, formats=["coco", "bop"]), out, seed=0)
    parts = json.loads((out / "coco/parts.json").read_text())
    tiles = []
    for image in parts["images"][::2]:
        rgb = cv2.imread(str(out / image["file_name"]))[..., ::-1]
        tiles += [rgb, render_image(out, image["id"], "parts", legend=False)]
    tiles = [cv2.resize(t, (400, 300), interpolation=cv2.INTER_AREA) for t in tiles]
    for k, title in enumerate(["PR scene", "parts.json", "DR scene", "parts.json"]):
        cv2.putText(tiles[k], title, (8, 22), cv2.FONT_HERSHEY_SIMPLEX, 0.6, (0, 0, 0), 2)
    cv2.imwrite(str(DOCS / "images" / "render_examples.png"), grid(tiles, 4)[..., ::-1])

    pair_figure(tmp / "pair")

    # one DR view: its depth feeds the sensor-model figure below
    cfg = RenderConfig(preset="dr", objects_per_scene=(5, 5), distractors_per_scene=(2, 2))
    ctx = setup({"render": cfg.model_dump(mode="json"), "mask_format": "rle"}, tmp / "ctx")
    rng = np.random.default_rng(5)
    models = [ctx.models[n] for n in cfg.objects]
    drop = ctx.physics.drop(models + ctx.distractors[:2], rng)
    shade, _ = shade_scene(ctx, rng, False, models, ctx.distractors[:2], drop.poses)
    cam = cfg.camera_intrinsics()
    target = np.mean([T[:3, 3] for T in drop.poses[:5]], axis=0)
    T_cw = inv_T(sample_camera(cfg.camera, target, rng)[0])
    row = [shade.render(cam, T_cw, dr_lighting(rng, target, 2), rng)]

    # depth sensor models on the same view
    depth = row[0].depth
    tiles = []
    for model in ("none", "xtion", "stereo"):
        d = depth_noise.apply(depth, cam.K, model, np.random.default_rng(0))
        on = d > 0
        lo, hi = depth[depth > 0].min(), depth[depth > 0].max()
        v = np.where(on, 255 - 255 * (d - lo) / max(hi - lo, 1e-6), 0).clip(0, 255)
        img = cv2.applyColorMap(v.astype(np.uint8), cv2.COLORMAP_VIRIDIS)[..., ::-1]
        img = np.where(on[..., None], img, 0).astype(np.uint8)  # black = no return
        img = cv2.resize(img, (400, 300), interpolation=cv2.INTER_NEAREST)
        cv2.putText(img, f"--depth-noise {model}", (8, 22), cv2.FONT_HERSHEY_SIMPLEX, 0.6,
                    (255, 255, 255), 2)
        tiles.append(img)
    cv2.imwrite(str(DOCS / "images" / "depth_noise.png"), grid(tiles, 3)[..., ::-1])
    shutil.rmtree(tmp, ignore_errors=True)


def pair_figure(pair: Path) -> None:
    """--preset pair: PR image | its parts | DR twin | its parts (the same labels)."""
    from datagen.jobs.render import run_render
    from datagen.scene.config import RenderConfig

    run_render(RenderConfig(scenes=1, views=2, preset="pair"), pair, seed=0)
    parts = json.loads((pair / "coco/parts.json").read_text())
    by_im = {im["im_id"]: im for im in parts["images"]}
    tiles = []
    for im_id in (0, 1):
        for im in (by_im[im_id], by_im[by_im[im_id]["pair_im_id"]]):
            rgb = cv2.imread(str(pair / im["file_name"]))[..., ::-1]
            tiles += [rgb, render_image(pair, im["id"], "parts", boxes=False, legend=False)]
    tiles = [cv2.resize(t, (320, 240), interpolation=cv2.INTER_AREA) for t in tiles]
    for k, title in enumerate(["PR image", "its parts", "DR twin", "its parts"]):
        cv2.putText(tiles[k], title, (8, 22), cv2.FONT_HERSHEY_SIMPLEX, 0.6, (0, 0, 0), 2)
    cv2.imwrite(str(DOCS / "images" / "render_pairs.png"), grid(tiles, 4)[..., ::-1])


def content_figure() -> None:
    """PR views of the YCB-Video classes among furniture and clutter: colour, depth, and
    the labelled objects (clutter, furniture and room unlabelled)."""
    import shutil
    import tempfile

    from pycocotools import mask as mask_util

    from datagen.jobs.render import run_render
    from datagen.scene.config import RenderConfig

    real = DOCS.parent.parent / "shared" / "data" / "ycbv_real"
    classes = (real / "classes.txt").read_text().split()
    tmp = Path(tempfile.mkdtemp())
    cfg = RenderConfig(preset="pr", scenes=2, views=2, objects=classes,
                       models=[str(real / "models")], camera_model="ycbv",
                       objects_per_scene=(4, 8), camera={"distance": (0.5, 1.2),
                                                         "pitch_deg": (25, 70)})
    run_render(cfg, tmp, seed=3)
    coco = json.loads((tmp / "coco/objects.json").read_text())
    tiles = []
    for im in coco["images"]:
        rgb = cv2.imread(str(tmp / im["file_name"]))[..., ::-1]
        depth = cv2.imread(str(tmp / im["file_name"]).replace("/rgb/", "/depth/")
                           .replace(".jpg", ".png"), -1).astype(float)
        on = depth > 0
        lo, hi = np.percentile(depth[on], [1, 99])
        v = np.where(on, 255 * (depth - lo) / max(hi - lo, 1), 0).clip(0, 255)
        dimg = np.where(on[..., None], cv2.applyColorMap(v.astype(np.uint8),
                                                          cv2.COLORMAP_VIRIDIS)[..., ::-1], 0)
        objs = np.zeros(depth.shape, bool)
        for a in coco["annotations"]:
            if a["image_id"] == im["id"]:
                objs |= mask_util.decode(a["segmentation"]).astype(bool)
        lab = (rgb * 0.35).astype(np.uint8)
        lab[objs] = (0.4 * rgb[objs] + 0.6 * np.array([0, 220, 0])).astype(np.uint8)
        tiles += [rgb, dimg.astype(np.uint8), lab]
    tiles = [cv2.resize(t, (320, 240), interpolation=cv2.INTER_AREA) for t in tiles]
    for k, title in enumerate(["PR image", "depth", "labelled objects"]):
        cv2.putText(tiles[k], title, (8, 22), cv2.FONT_HERSHEY_SIMPLEX, 0.6, (255, 255, 255), 2)
    cv2.imwrite(str(DOCS / "images" / "render_content.png"), grid(tiles, 3)[..., ::-1])
    shutil.rmtree(tmp, ignore_errors=True)


def sim2real_figure(before: Path, after: Path) -> None:
    """bench/sim2real.py's real-prediction strips, captioned, one above the other."""
    rows = []
    for path, title in ((before, "before: PR room, exact depth"),
                        (after, "after: furniture and clutter, xtion depth")):
        img = cv2.imread(str(path))
        bar = np.full((28, img.shape[1], 3), 255, np.uint8)
        cv2.putText(bar, title + "  (green: found, red: false positive, blue: missed)",
                    (8, 20), cv2.FONT_HERSHEY_SIMPLEX, 0.55, (0, 0, 0), 1)
        rows += [bar, img]
    img = np.concatenate(rows, 0)
    img = cv2.resize(img, None, fx=0.75, fy=0.75, interpolation=cv2.INTER_AREA)
    cv2.imwrite(str(DOCS / "images" / "sim2real_predictions.png"), img)


def transmixup_figure(source: Path, root: Path) -> None:
    """The 3 ClearGrasp originals, then generated images, and two with their masks."""
    src = json.loads((source / "annotations.json").read_text())
    out = json.loads((root / "coco/objects.json").read_text())
    tiles = []
    for im in src["images"][:3]:
        img = np.ascontiguousarray(cv2.imread(str(source / im["file_name"]))[..., ::-1])
        cv2.putText(img, "original", (20, 60), cv2.FONT_HERSHEY_SIMPLEX, 2, (255, 255, 255), 4)
        tiles.append(img)
    for im in out["images"][3:12]:
        tiles.append(cv2.imread(str(root / im["file_name"]))[..., ::-1])
    for im in out["images"][:4]:
        tiles.append(render_image(root, im["id"], "objects", boxes=False, legend=False))
    tiles = [cv2.resize(t, (384, 216), interpolation=cv2.INTER_AREA) for t in tiles]
    cv2.imwrite(str(DOCS / "images" / "transmixup_examples.png"), grid(tiles, 4)[..., ::-1])


def label_icp_figure(icp: Path, parts: Path) -> None:
    """Top: the first row of label-icp's contact sheet (fitted models over the RGB); below:
    the affordances parts-from-poses labels on four frames of the same capture."""
    sheet = cv2.imread(str(icp / "contact_sheet.png"))[..., ::-1]
    top = sheet[:240]
    images = json.loads((parts / "coco/affordances.json").read_text())["images"]
    picks = [images[k]["id"] for k in np.linspace(0, len(images) - 1, 4).round().astype(int)]
    tiles = [cv2.resize(render_image(parts, i, "affordances", legend=False), (320, 240),
                        interpolation=cv2.INTER_AREA) for i in picks]
    cv2.imwrite(str(DOCS / "images" / "label_icp.png"),
                np.concatenate([top, grid(tiles, 4)], axis=0)[..., ::-1])


def refer_figure(root: Path) -> None:
    """Six refs of different kinds: the target tinted red, an anchor blue, the sentence."""
    import pickle

    from pycocotools import mask as mu

    refs = pickle.loads((root / "refer" / "refs(unc).p").read_bytes())
    inst = json.loads((root / "refer" / "instances.json").read_text())
    anns = {a["id"]: a for a in inst["annotations"]}
    ims = {i["id"]: i for i in inst["images"]}
    picks = []
    for kind in ("class", "location", "relation", "relation", "location", "class"):
        r = next((r for r in refs if r["kind"] == kind and r not in picks
                  and r["image_id"] not in {p["image_id"] for p in picks}), None)
        if r is not None:
            picks.append(r)
    tiles = []
    for r in picks:
        img = cv2.imread(str(root / ims[r["image_id"]]["file_name"]))[..., ::-1].copy()
        for ann_id, colour in [(r["ann_id"], (255, 40, 40))] + \
                [(a, (40, 90, 255)) for a in r["anchor_ann_ids"]]:
            m = mu.decode(anns[ann_id]["segmentation"]).any(axis=2)  # refer.py: [rle]
            img[m] = (0.3 * img[m] + 0.7 * np.array(colour)).astype(np.uint8)
            edge, _ = cv2.findContours(m.astype(np.uint8), cv2.RETR_EXTERNAL,
                                       cv2.CHAIN_APPROX_NONE)
            cv2.drawContours(img, edge, -1, (255, 255, 255), 2)
        tile = cv2.resize(img, (480, 360), interpolation=cv2.INTER_AREA)
        text = r["sentences"][0]["raw"]
        lines = [text[:48], text[48:]] if len(text) > 48 else [text]
        cv2.rectangle(tile, (0, 0), (480, 10 + 22 * len(lines)), (0, 0, 0), -1)
        for k, line in enumerate(lines):
            cv2.putText(tile, line, (8, 24 + 22 * k), cv2.FONT_HERSHEY_SIMPLEX, 0.6,
                        (255, 255, 255), 1, cv2.LINE_AA)
        tiles.append(tile)
    cv2.imwrite(str(DOCS / "images" / "refer_examples.png"), grid(tiles, 3)[..., ::-1])


if __name__ == "__main__":
    if sys.argv[1:2] == ["--transmixup"]:
        transmixup_figure(Path(sys.argv[2]), Path(sys.argv[3]))
    elif sys.argv[1:2] == ["--render"]:
        render_figures()
    elif sys.argv[1:2] == ["--pairs"]:
        import tempfile

        pair_figure(Path(tempfile.mkdtemp()) / "pair")
    elif sys.argv[1:2] == ["--content"]:
        content_figure()
    elif sys.argv[1:2] == ["--sim2real"]:
        sim2real_figure(Path(sys.argv[2]), Path(sys.argv[3]))
    elif sys.argv[1:2] == ["--refer"]:
        refer_figure(Path(sys.argv[2]))
    elif sys.argv[1:2] == ["--label-icp"]:
        label_icp_figure(Path(sys.argv[2]), Path(sys.argv[3]))
    elif sys.argv[1:2] == ["--pfp"]:
        parts_from_poses(Path(sys.argv[2]), Path(sys.argv[3]))
    else:
        main(Path(sys.argv[1] if len(sys.argv) > 1 else "outputs/demo"))
