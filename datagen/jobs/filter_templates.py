"""`datagen filter PRED --templates DIR`: TrInSeg's template filtering of predicted instance
masks (datagen.eval.template_filter), with the kept fraction for a range of thresholds."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from datagen.errors import InputError
from datagen.eval.template_filter import match
from datagen.io.coco import finite_box
from datagen.limits import check_image_size
from datagen.paths import atomic_write_text, read_json, resolved

#: the two readings of TrInSeg's threshold: keep when IoU >= eta, or when 1 - IoU <= eta
MODES = ("iou", "distance")
#: which category ids the predictions use: the COCO file's the templates were cut from
#: (`source_id`), or the templates' own 1..C (what a model trained on transmixup's output
#: predicts)
IDS = ("source", "templates")
SWEEP = (0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9)
#: category_map's value for an id that names one class as the COCO file's id and another
#: as the templates' 1..C
AMBIGUOUS = -1


def read_templates(folder: Path) -> dict[int, list[tuple[str, np.ndarray]]]:
    from datagen.io.readers import read_png, strict_int

    man = Path(folder) / "templates.json"
    data = read_json(man, "templates.json (a `datagen templates` output)")
    if not isinstance(data, dict) or not isinstance(data.get("templates"), list):
        raise InputError("not a `datagen templates` output (no 'templates' list)", man)
    out: dict[int, list[tuple[str, np.ndarray]]] = {}
    for k, t in enumerate(data["templates"]):
        if not isinstance(t, dict) or "category_id" not in t or not isinstance(t.get("mask"),
                                                                              str):
            raise InputError(f"template {k}: needs category_id and mask", man)
        cat = strict_int(t["category_id"], f"template {k}: category_id", man)
        rel = t["mask"]
        p = resolved(Path(folder) / rel)
        if resolved(folder) not in p.parents:
            raise InputError(f"template {k}: its mask path leaves the templates folder", man)
        out.setdefault(cat, []).append((rel, read_png(p, "template mask") > 127))
    if not out:
        raise InputError("the templates folder holds no templates", man)
    return out


def category_map(folder: Path, data: object, ids: str | None, pred: Path
                 ) -> tuple[dict[int, int], str]:
    """(prediction category id -> template category id, the renumbering as text).
    `templates` renumbers the source COCO's categories 1..C (keeping `source_id`): where the
    two numberings differ, a prediction's id names one class in one and another in the
    other, and a guess would compare masks with the wrong class's templates. The map: by
    category name when PRED is a COCO file with categories (and `ids` is not given); as
    `ids` says; else each id only one numbering has, or that names the same class in both,
    and AMBIGUOUS for the others (refused when a prediction has one). A templates.json
    without `categories` (written by hand) is read as numbered as the predictions."""
    man = Path(folder) / "templates.json"
    manifest = read_json(man, "templates.json")
    cats = manifest.get("categories") if isinstance(manifest, dict) else None
    if cats is None:
        return {}, ""
    def whole(v: object) -> bool:
        return isinstance(v, int) and not isinstance(v, bool)

    if not isinstance(cats, list) or not all(
            isinstance(c, dict) and whole(c.get("id")) and whole(c.get("source_id", 0))
            for c in cats):
        raise InputError("templates.json: 'categories' must be a list of {id, name, "
                         "source_id} with integer ids", man)
    source = {c["id"]: c.get("source_id", c["id"]) for c in cats}
    renum = ", ".join(f"{s}->{i}" for i, s in sorted(source.items()) if s != i)
    if ids is not None and ids not in IDS:
        raise InputError(f"--ids must be source or templates, not {ids!r}")
    if ids is None and isinstance(data, dict) and isinstance(data.get("categories"), list):
        by_name = {c.get("name"): c["id"] for c in cats}
        out = {}
        for c in data["categories"]:
            if isinstance(c, dict) and isinstance(c.get("id"), int) and c.get("name") in by_name:
                out[c["id"]] = by_name[c["name"]]
        if out:
            return out, renum
    own = {i: i for i in source}
    by_source = {s: i for i, s in source.items()}
    if ids == "templates":
        return own, renum
    if ids == "source":
        return by_source, renum
    both = {c: {m[c] for m in (own, by_source) if c in m} for c in {*own, *by_source}}
    return {c: t.pop() if len(t) == 1 else AMBIGUOUS for c, t in both.items()}, renum


def _ambiguous(renum: str, pred: Path, k: int, cat: int) -> InputError:
    return InputError(f"prediction {k}: category {cat} is one class in the COCO file the "
                      f"templates were cut from and another in the templates' renumbering "
                      f"({renum}): say which ids the predictions use, --ids source (the COCO "
                      "file's) or --ids templates (1..C, as transmixup's output has them)", pred)


def _passes(iou: float, eta: float, mode: str) -> bool:
    return iou >= eta if mode == "iou" else 1.0 - iou <= eta


def filter_predictions(pred: Path, templates: Path, out: Path, threshold: float = 0.7,
                       score_threshold: float = 0.5, mode: str = "iou",
                       mirror: bool = True, ids: str | None = None) -> dict:
    from datagen.masks import decode_or_refuse as decode

    if mode not in MODES:
        raise InputError(f"--mode must be iou or distance, not {mode!r}")
    tpl = read_templates(templates)
    data = read_json(pred, "predictions")
    if isinstance(data, dict) and isinstance(data.get("annotations"), list):
        anns, sizes = data["annotations"], _image_sizes(data.get("images", []), pred)
    elif isinstance(data, list):
        anns, sizes = data, {}
    else:
        raise InputError("expected a COCO results list or a COCO file with annotations", pred)
    to_tpl, renum = category_map(templates, data, ids, pred)
    to_tpl = to_tpl or {c: c for c in tpl}  # (no categories to map by)
    scored = []
    for k, a in enumerate(anns):
        if not isinstance(a, dict) or "segmentation" not in a or "category_id" not in a:
            raise InputError(f"prediction {k}: needs category_id and segmentation", pred)
        cat = a["category_id"]
        if isinstance(cat, bool) or not isinstance(cat, int):
            raise InputError(f"prediction {k}: category_id must be an integer, not {cat!r}",
                             pred)
        if to_tpl.get(cat) == AMBIGUOUS:
            raise _ambiguous(renum, pred, k, cat)
        if to_tpl.get(cat) not in tpl:
            have = sorted(p for p, t in to_tpl.items() if t in tpl or t == AMBIGUOUS)
            raise InputError(f"prediction {k}: no template of category {cat} (templates "
                             f"for the predictions' ids {have})", pred)
        cat = to_tpl[cat]
        if "bbox" in a and not finite_box(a["bbox"]):
            raise InputError(f"prediction {k}: bbox must be 4 finite numbers [x, y, w, h] "
                             "with w, h >= 0", pred)
        seg = a["segmentation"]
        if isinstance(seg, dict) and isinstance(seg.get("size"), list) and \
                len(seg["size"]) == 2:
            h, w = seg["size"]
        elif a.get("image_id") in sizes:
            h, w = sizes[a["image_id"]]
        else:
            raise InputError(f"prediction {k}: polygons need the image size: give a COCO "
                             "file with images, or RLE", pred)
        score = a.get("score", 1.0)
        if isinstance(score, bool) or not isinstance(score, (int, float)) or \
                not np.isfinite(score):
            raise InputError(f"prediction {k}: 'score' must be a finite number", pred)
        w, h = check_image_size(w, h, str(pred), f"prediction {k}: the image")
        m = decode(seg, h, w, f"{pred}: prediction {k}")
        best = match(m, [t for _, t in tpl[cat]], mirror=mirror)
        scored.append((a, best, cat))
    kept = []
    for a, best, cat in scored:
        if float(a.get("score", 1.0)) >= score_threshold and _passes(best.iou, threshold, mode):
            kept.append({**a, "template_score": round(best.iou, 4),
                         "template_angle_deg": round(best.angle_deg, 2),
                         "template_scale": best.scale, "template_mirror": best.mirror,
                         "template": tpl[cat][best.template][0]
                         if best.template >= 0 else None})
    n = len(scored)
    sweep = {m: {f"{eta:.1f}": round(sum(float(a.get("score", 1.0)) >= score_threshold and
                                         _passes(b.iou, eta, m) for a, b, _ in scored) / n, 4)
                 if n else 0.0 for eta in SWEEP} for m in MODES}
    result = {**data, "annotations": kept} if isinstance(data, dict) else kept
    atomic_write_text(Path(out), json.dumps(result))
    report = {"predictions": n, "kept": len(kept), "threshold": threshold, "mode": mode,
              "score_threshold": score_threshold, "kept_fraction_by_threshold": sweep}
    atomic_write_text(Path(out).with_name(Path(out).stem + "_report.json"),
                      json.dumps(report, indent=2))
    return report


def _image_sizes(images: object, path: Path) -> dict[int, tuple[int, int]]:
    """{image id: (height, width)} of a COCO file's images, checked."""
    if not isinstance(images, list):
        raise InputError("'images' must be a list", path)
    out = {}
    for k, im in enumerate(images):
        if not isinstance(im, dict) or isinstance(im.get("id"), bool) or \
                not isinstance(im.get("id"), int):
            raise InputError(f"images[{k}]: needs an integer id", path)
        w, h = check_image_size(im.get("width"), im.get("height"), str(path),
                                f"image {im['id']}")
        out[im["id"]] = (h, w)
    return out
