"""`datagen templates`: per-category patches and masks of the isolated instances of a few
annotated images (TrInSeg's templates, for filtering predictions downstream)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from datagen.io.images import write_png
from datagen.outdir import check_output_folder, mark_output, staged_folder
from datagen.paths import atomic_write_text, slug
from datagen.transmixup.mix import MixConfig, sources_of, warn_few_shots
from datagen.transmixup.source import read_image


def write_templates(coco: Path, out: Path, shots: int, seed: int,
                    images_root: Path | None = None, overwrite: bool = False) -> dict:
    """Per category: each isolated instance of the shot images as a centred square patch
    (RGBA, alpha = mask) and its mask, plus `templates.json`."""
    out = Path(out)
    cfg = MixConfig(coco=str(coco), images_root=str(images_root or ""), shots=shots)
    src, shot_ids, sources = sources_of(cfg, seed)
    check_output_folder(out, inputs=(Path(coco), src.images_root), replace=overwrite)
    stage = staged_folder(out, replace=overwrite)  # refusals come before the --shots warning
    warn_few_shots(cfg.shots, len(shot_ids), cfg.coco)
    with stage as tmp:
        mark_output(tmp, "templates")
        return _write(tmp, coco, seed, src, shot_ids, sources)


def _write(out: Path, coco: Path, seed: int, src, shot_ids: list[int],  # noqa: ANN001
           sources: list) -> dict:
    names = {c["id"]: c["name"] for c in src.categories}
    entries = []
    images = {iid: read_image(src.images[iid]) for iid in shot_ids}
    for p in sources:
        m = p.inst.mask
        x, y, bw, bh = m.bbox
        side = int(max(bw, bh))
        patch = np.zeros((side, side, 4), np.uint8)
        ox, oy = (side - bw) // 2, (side - bh) // 2
        crop = images[p.image_id][y:y + bh, x:x + bw]
        cm = m.tight().crop
        patch[oy:oy + bh, ox:ox + bw, :3][cm] = crop[cm]
        patch[oy:oy + bh, ox:ox + bw, 3] = cm.astype(np.uint8) * 255
        # category names come from the COCO file: slugged, so no name leaves --out
        folder = f"{p.inst.category:03d}_{slug(names[p.inst.category])}"
        stem = f"{folder}/img{p.image_id}_ann{p.inst.ann_id}"
        write_png(out / f"{stem}.png", patch)
        write_png(out / f"{stem}_mask.png", patch[..., 3])
        entries.append({"category_id": p.inst.category, "category": names[p.inst.category],
                        "file": f"{stem}.png", "mask": f"{stem}_mask.png",
                        "source_image_id": p.image_id, "source_ann_id": p.inst.ann_id,
                        "source_bbox": [int(x), int(y), int(bw), int(bh)],
                        "area": m.area, "size": side})
    manifest = {"coco": str(coco), "seed": seed, "shots": shot_ids,
                "categories": src.categories, "templates": entries}
    atomic_write_text(out / "templates.json", json.dumps(manifest, indent=2))
    return manifest
