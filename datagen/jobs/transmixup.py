"""`datagen transmixup`: few-shot instance data by alpha-blended copy-paste (the algorithm is
datagen.transmixup.mix). One item is one output image; image i draws its base image and the
number of pastes from stream "layout" and paste j from ("paste", j) of `Streams(seed, i)`."""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import TypedDict

import numpy as np

from datagen.errors import InputError
from datagen.io.coco import CocoFile, annotation
from datagen.io.dataset import manifest_head, tool_info
from datagen.io.images import write_jpg, write_png
from datagen.labels.records import MaskRecord, mask_record
from datagen.paths import atomic_write_text, files_digest, relative_to
from datagen.run.runner import Backend, Job, LocalBackend, Records, check_run, run_job
from datagen.run.seeds import Streams
from datagen.transmixup.mix import (
    Layer,
    MixConfig,
    Paste,
    Region,
    affine,
    drop_fragments,
    parse_region,
    paste_one,
    pixel_floor,
    region_box,
    sources_of,
    warn_few_shots,
)
from datagen.transmixup.source import CocoSource, read_image


class MixInstance(TypedDict):
    category_id: int
    iscrowd: int
    mask: MaskRecord
    occluded_fraction: float
    source_image_id: int
    source_ann_id: int
    affine: list[list[float]] | None  # 2x3, source box -> output pixels; None: base instance
    alpha: float | None
    depth_order: int  # 0 = base instance, k = the k-th paste


class MixRecord(TypedDict):
    index: int
    file_name: str
    width: int
    height: int
    base_image_id: int
    pastes: int
    instances: list[MixInstance]


@dataclass
class Context:
    cfg: MixConfig
    out: Path
    src: CocoSource
    shots: list[int]
    images: dict[int, np.ndarray]  # decoded shot images (BGR)
    sources: list[Paste]
    region: Region


def setup(config: dict, out: Path) -> Context:
    cfg = MixConfig.model_validate(config["mix"])
    src, shots, sources = sources_of(cfg, config["seed"])
    images = {iid: read_image(src.images[iid]) for iid in shots}
    for p in sources:
        p.cut(images[p.image_id])
    return Context(cfg, Path(out), src, shots, images, sources, parse_region(cfg.region))


def work(ctx: Context, index: int, streams: Streams) -> MixRecord:
    cfg = ctx.cfg
    rng = streams.rng("layout")
    base = ctx.shots[int(rng.integers(len(ctx.shots)))]
    k = int(rng.integers(cfg.min_pastes, cfg.max_pastes + 1))
    img = ctx.images[base].copy()
    h, w = img.shape[:2]
    base_insts = ctx.src.images[base].instances
    layers = [Layer(i.category, i.mask, i.mask.area, i.iscrowd,
                    {"source_image_id": base, "source_ann_id": i.ann_id, "affine": None,
                     "alpha": None, "depth_order": 0}) for i in base_insts]
    rx0, ry0, rx1, ry1 = region_box(ctx.region, base_insts, w, h)
    for order in range(1, k + 1):
        prng = streams.rng("paste", order)
        p = ctx.sources[int(prng.integers(len(ctx.sources)))]
        assert p.rgb is not None
        A, cw, ch = affine(prng, cfg, p.rgb.shape[1], p.rgb.shape[0])
        cx, cy = prng.uniform(rx0, rx1), prng.uniform(ry0, ry1)
        x0, y0 = int(round(cx - cw / 2)), int(round(cy - ch / 2))
        alpha = float(prng.uniform(*cfg.alpha))
        label = paste_one(img, p, A, cw, ch, x0, y0, alpha)
        if label is None:
            continue
        if cfg.occlusion == "subtract":
            for lay in layers:
                lay.subtract(label)
        A_img = A.copy()
        A_img[:, 2] += (x0, y0)  # patch (source box) -> output image pixels
        layers.append(Layer(p.inst.category, label, label.area, False,
                            {"source_image_id": p.image_id, "source_ann_id": p.inst.ann_id,
                             "source_box_xy": list(p.box_xy),
                             "affine": [[float(v) for v in row] for row in A_img],
                             "alpha": alpha, "depth_order": order}))
    floor = pixel_floor(w, h)
    instances: list[MixInstance] = []
    for lay in layers:
        m = drop_fragments(lay.mask, max(4, floor // 4)) if lay.touched else lay.mask
        px = m.area
        if px == 0 or (not lay.iscrowd and (px < floor or px < cfg.min_visible * lay.area0)):
            continue
        rec = mask_record(m, "rle")
        assert rec is not None
        instances.append({"category_id": lay.category, "iscrowd": int(lay.iscrowd),
                          "mask": rec,
                          "occluded_fraction": 1.0 - px / lay.area0 if lay.area0 else 0.0,
                          **lay.info})  # type: ignore[typeddict-item]
    name = f"images/{index:06d}.{cfg.image_format}"
    (write_jpg if cfg.image_format == "jpg" else write_png)(ctx.out / name, img)
    return {"index": index, "file_name": name, "width": w, "height": h, "base_image_id": base,
            "pastes": k, "instances": instances}


def write_coco(out: Path, records: Records, categories: list[dict], info: dict) -> dict:
    """coco/objects.json from the records, one at a time (ids from 1, area/bbox from the
    final masks, as recorded)."""
    f = CocoFile(out / "coco" / "objects.json", {**info, "view": "objects"}, categories)
    images: list[dict] = []
    n_pasted = 0
    for r in records:
        iid = len(images) + 1
        images.append({"id": iid, "file_name": r["file_name"], "width": r["width"],
                       "height": r["height"], "license": 1,
                       "base_image_id": r["base_image_id"]})
        for inst in r["instances"]:
            extra = {k: v for k, v in inst.items() if k not in ("category_id", "mask",
                                                                "iscrowd")}
            a = annotation(f.n + 1, iid, inst["category_id"], inst["mask"], **extra)
            a["iscrowd"] = inst["iscrowd"]
            f.add(a)
            n_pasted += inst["depth_order"] > 0
    f.close(images)
    return {"images": len(images), "annotations": f.n, "pasted": int(n_pasted)}


def run_transmixup(cfg: MixConfig, out: Path, seed: int, workers: int = 1,
                   resume: bool = False,
        overwrite: bool = False, command: str = "datagen transmixup",
                   backend: Backend | None = None) -> dict:
    src, shots, sources = sources_of(cfg, seed)  # input errors surface before any output
    for iid in shots:
        read_image(src.images[iid])
    _, box = parse_region(cfg.region)
    for iid in shots if box is not None else ():  # (paste centres go inside the box)
        x0, y0, x1, y1 = box  # type: ignore[misc]
        im = src.images[iid]
        if x1 <= 0 or y1 <= 0 or x0 >= im.width or y0 >= im.height:
            raise InputError(f"--region {cfg.region}: outside shot image {iid} "
                             f"({im.width}x{im.height}): nothing could be pasted in it")
    # the COCO file and the shot images by content: --resume refuses changed inputs
    inputs = {"coco": files_digest([Path(cfg.coco)], content=True),
              "shots": files_digest([src.images[i].path for i in shots], content=True)}
    job = Job(name="transmixup", out=Path(out), seed=seed, n_items=cfg.num_images,
              config={"mix": cfg.model_dump(mode="json"), "seed": seed, "inputs": inputs},
              setup=setup, work=work, unit="images", batch=16,
              inputs=(Path(cfg.coco), src.images_root,
                      *(src.images[i].path for i in shots)))
    check_run(job, resume, overwrite)  # refusals first, then the warning
    warn_few_shots(cfg.shots, len(shots), cfg.coco)
    with run_job(job, backend or LocalBackend(workers), resume, overwrite) as (records, stats):
        info = {**tool_info(command, seed), "arguments": cfg.model_dump(mode="json")}
        counts = write_coco(Path(out), records, src.categories, info)
        shot_files = [{"image_id": i,
                       "file_name": str(relative_to(src.images[i].path, src.images_root))}
                      for i in shots]
        manifest = {**manifest_head(command, seed), "config": cfg.model_dump(mode="json"),
                    "shots": shot_files,
                    "sources": len(sources), "categories": src.categories,
                    "input": {"images_missing": src.missing,
                              "images_unannotated": src.unannotated},
                    "counts": counts, "files": {"coco": ["coco/objects.json"]}}
        atomic_write_text(Path(out) / "dataset.json", json.dumps(manifest, indent=2,
                                                                 sort_keys=True))
    manifest["run"] = stats
    return manifest
