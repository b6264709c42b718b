"""`datagen refer OUT`: referring expressions for every labelled view of a datagen output,
each verified to pick out exactly its target, in the REFER layout (refer.py, LAVT, CRIS)
and OCID-Ref's expression layout; optionally an xyz map per view.

Reads OUT/coco/objects.json (and parts.json for the part kind), the images, and for xyz the
depth: a BOP tree's `<split>/<scene>/depth/` with scene_camera.json's depth_scale, or a
YCB-Video frame's `-depth.png` with its `-meta.mat` factor_depth (through the colour link).
"""

from __future__ import annotations

import contextlib
import json
import pickle
import string
from collections import Counter, defaultdict
from pathlib import Path

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from datagen.errors import InputError
from datagen.io.outputs import read_manifest, read_view, read_view_image
from datagen.outdir import check_spares_inputs, staged_folder
from datagen.paths import atomic_write_text, link_file, read_yaml, specs_dir
from datagen.refer.expressions import KINDS, Obj, Query, colour_name, phrase, tokens, verified
from datagen.refer.views import (
    camera_up,
    depth_files,
    depth_of,
    source_dataset,
    xyz_map,
    xyz_png,
)
from datagen.run.seeds import Streams

DEFAULT_TEMPLATES = Path(__file__).resolve().parent.parent / "data" / "refer_templates.yaml"
#: the fields a template may use, plain (no attribute, index, conversion or format spec)
FIELDS = ("name", "object", "color", "where", "relation", "anchor", "part")
TEMPLATE_KINDS = ("class", "attribute", "location", "relation", "superlative", "part")
SPLITS = (("train", 0.7), ("val", 0.1), ("testA", 0.1), ("testB", 0.1))


class ReferConfig(BaseModel):
    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)

    out: str
    templates: str = ""  # "" = the shipped datagen/data/refer_templates.yaml
    kinds: list[str] = Field(default_factory=lambda: list(KINDS))
    per_object: int = Field(3, ge=1, le=100)
    min_visible: float = Field(0.3, ge=0, le=1)
    xyz: bool = False
    xyz_png: bool = False  # also xyz/NNNNNN.png: 16-bit, views.XYZ_PNG_RANGE mapped to 1..65535
    seed: int = Field(0, ge=0)
    formats: list[str] = Field(default_factory=lambda: ["refcoco", "ocid"])
    overwrite: bool = False


def read_templates(path: Path) -> dict[str, list[str]]:
    data = read_yaml(path, "templates file")
    if not isinstance(data, dict):
        raise InputError("expected a mapping of kind -> list of templates", path)
    out = {}
    for kind, items in data.items():
        if kind not in TEMPLATE_KINDS:
            raise InputError(f"unknown kind {kind!r} (have {', '.join(TEMPLATE_KINDS)})", path)
        if not isinstance(items, list) or not items or \
                not all(isinstance(t, str) and t.strip() for t in items):
            raise InputError(f"{kind}: expected a non-empty list of strings", path)
        for t in items:
            try:
                fields = [f if not (spec or conv) else f"{f}!{conv}:{spec}"
                          for _, f, spec, conv in string.Formatter().parse(t) if f is not None]
            except ValueError as e:
                raise InputError(f"{kind}: template {t!r}: {e}", path) from None
            bad = [f for f in fields if f not in FIELDS]
            if bad or len(t) > 200:
                raise InputError(f"{kind}: template {t!r} has an unknown field ({bad[0]!r}; "
                                 f"fields: {', '.join(FIELDS)})" if bad else
                                 f"{kind}: a template is longer than 200 characters", path)
        out[kind] = items
    missing = [k for k in TEMPLATE_KINDS if k not in out]
    if missing:
        raise InputError(f"no templates for {', '.join(missing)}", path)
    return out


def _names(root: Path, categories: list[dict]) -> dict[int, list[str]]:
    """Spoken names per category id: the spec's `names` (the specs the output was made
    with: dataset.json's config, else the shipped ones), else the category name."""
    from datagen.specs.load import find_specs
    from datagen.specs.schema import ObjectSpec, read_spec

    folder = specs_dir()
    cfg = (read_manifest(root) or {}).get("config")
    s = cfg.get("specs") if isinstance(cfg, dict) else None
    if isinstance(s, str) and s and Path(s).is_dir():
        folder = Path(s)
    specs: dict[str, ObjectSpec] = {}
    for p in find_specs(folder):
        spec = read_spec(p)
        specs[spec.name] = spec
    out = {}
    for c in categories:
        found = specs.get(c["name"])
        out[c["id"]] = found.spoken_names() if found else \
            [c["name"].replace("_", " ").lower()]
    return out


def _split_of(scenes: list[int], rng: np.random.Generator) -> dict[int, str]:
    """Scenes shuffled (the seed's "refer-split" stream) and cut 70/10/10/10 (train, val,
    testA, testB); every split gets a scene once there are four."""
    order = [scenes[k] for k in rng.permutation(len(scenes))]
    n = len(order)
    counts = [max(1, round(f * n)) if n >= 4 else 0 for _, f in SPLITS[1:]]
    out, k = {}, 0
    for (name, _), c in zip(SPLITS[1:], counts, strict=True):
        for s in order[k:k + c]:
            out[s] = name
        k += c
    for s in order[k:]:
        out[s] = "train"
    return out


def run_refer(cfg: ReferConfig) -> dict:
    from datagen.masks import decode_or_refuse as decode

    root = Path(cfg.out)
    bad = [k for k in cfg.kinds if k not in KINDS]
    if bad or not cfg.kinds:
        raise InputError(f"--kinds: unknown {', '.join(bad) or '(none)'}; have "
                         f"{', '.join(KINDS)}")
    bad = [f for f in cfg.formats if f not in ("refcoco", "ocid")]
    if bad or not cfg.formats:
        raise InputError(f"--formats: unknown {', '.join(bad) or '(none)'}; have refcoco, ocid")
    objects_path = root / "coco" / "objects.json"
    if not objects_path.is_file():
        raise InputError("not a datagen output with COCO labels (no coco/objects.json)", root)
    templates = read_templates(Path(cfg.templates) if cfg.templates else DEFAULT_TEMPLATES)
    coco = read_view(root, "objects")
    parts_coco = read_view(root, "parts") if (root / "coco" / "parts.json").is_file() else None
    names = _names(root, coco["categories"])
    source = source_dataset(root)
    # what refer reads, which the refer/ (and xyz/) it replaces may not hold
    reads = [objects_path, root / "coco" / "parts.json", source, *(
        root / im["file_name"] for im in coco["images"]),
        *(f for im in coco["images"] for f in depth_files(root, im, source)),
        *((Path(cfg.templates),) if cfg.templates else ())]
    for sub in ("refer", "xyz") if cfg.xyz else ("refer",):
        if ((root / sub).exists() or (root / sub).is_symlink()) and not cfg.overwrite:
            raise InputError(f"{sub}/ exists already (pass --overwrite to replace it)", root)
        check_spares_inputs(root / sub, reads, replace=True, what=f"{sub}/")
    by_image: dict[int, list[dict]] = defaultdict(list)
    for a in coco["annotations"]:
        by_image[a["image_id"]].append(a)
    part_anns: dict[int, list[dict]] = defaultdict(list)
    part_name = {}
    if parts_coco:
        part_name = {c["id"]: c["name"].split("/", 1)[-1].replace("_", " ")
                     for c in parts_coco["categories"]}
        for a in parts_coco["annotations"]:
            part_anns[a["object_ann_id"]].append(a)
    streams = Streams(cfg.seed, 0)  # one stream per purpose: the split and the sentences
    rng = streams.rng("refer-sentences")  # do not draw the same numbers
    scenes = sorted({int(im.get("scene_id", 0)) for im in coco["images"]})
    split_of = _split_of(scenes, streams.rng("refer-split"))
    refs: list[dict] = []
    part_refs: list[dict] = []
    ocid: dict[str, dict] = {}
    stats: dict[str, Counter] = {k: Counter() for k in KINDS}
    examples: dict[str, list[str]] = {k: [] for k in KINDS}
    sent_id = 0
    xyz_written, xyz_missing = 0, 0
    # the old refer/ (and xyz/) are replaced only once the new ones are complete
    xyz_stage = staged_folder(root / "xyz", replace=cfg.overwrite) if cfg.xyz else None
    with staged_folder(root / "refer", replace=cfg.overwrite) as tmp, \
            xyz_stage or contextlib.nullcontext(tmp / "_xyz") as xyz_tmp:
        for im in coco["images"]:
            anns = by_image.get(im["id"], [])
            if not anns:
                continue
            h, w = int(im["height"]), int(im["width"])
            rgb = read_view_image(root, im, root)
            objs = []
            for a in anns:
                m = decode(a["segmentation"], h, w, f"{objects_path}: annotation {a['id']}")
                if not m.any() or "T_cam_obj" not in a:
                    continue
                ys, xs = np.nonzero(m)
                objs.append(Obj(a["id"], names[a["category_id"]],
                                (float(xs.mean()) / w, float(ys.mean()) / h),
                                np.asarray(a["T_cam_obj"], float)[:3, 3],
                                colour_name(rgb[m]),
                                float(a.get("visib_fract", 1.0)) >= cfg.min_visible,
                                {part_name[p["category_id"]]: p["id"]
                                 for p in part_anns.get(a["id"], [])}))
            up = camera_up(root, im, source)
            split = split_of.get(int(im.get("scene_id", 0)), "train")
            cat_of = {a["id"]: a["category_id"] for a in anns}
            bbox_of = {a["id"]: a["bbox"] for a in anns}
            for o in objs:
                if not o.visible:
                    continue
                kept, dropped = verified(o, objs, up)
                for kind, n in dropped.items():
                    stats[kind]["dropped"] += n
                kept = [q for q in kept if q.kind in cfg.kinds]
                for q in kept:
                    stats[q.kind]["kept"] += 1
                order = rng.permutation(len(kept))
                chosen = _varied([kept[k] for k in order], cfg.per_object)
                for q in chosen:
                    tkind = "superlative" if q.relation in ("closest", "farthest") else q.kind
                    tid = int(rng.integers(len(templates[tkind])))
                    text = phrase(q, templates[tkind][tid])
                    sent_id += 1
                    refs.append(_ref(len(refs), o.ann_id, im, cat_of[o.ann_id], split, sent_id,
                                     text, q, tid))
                    ocid[str(sent_id)] = _ocid(im, o, names[cat_of[o.ann_id]][0],
                                               bbox_of[o.ann_id], text, q)
                    stats[q.kind]["written"] += 1
                    if len(examples[q.kind]) < 5:
                        examples[q.kind].append(text)
                if "part" in cfg.kinds and chosen and o.parts:
                    q = chosen[0]
                    tkind = "superlative" if q.relation in ("closest", "farthest") else q.kind
                    of = phrase(q, templates[tkind][0])
                    for pname, pid in o.parts.items():
                        tid = int(rng.integers(len(templates["part"])))
                        text = phrase(q, templates["part"][tid], part=pname, of=of)
                        sent_id += 1
                        pc = next(p["category_id"] for p in part_anns[o.ann_id]
                                  if p["id"] == pid)
                        r = _ref(len(part_refs), pid, im, pc, split, sent_id, text, q, tid)
                        r["kind"], r["object_ann_id"] = "part", o.ann_id
                        part_refs.append(r)
                        stats["part"]["written"] += 1
                        stats["part"]["kept"] += 1
                        if len(examples["part"]) < 5:
                            examples["part"].append(text)
            if cfg.xyz:
                d = depth_of(root, im, source)
                if d is None:
                    xyz_missing += 1
                else:
                    xyz_tmp.mkdir(exist_ok=True)
                    K = np.reshape(np.asarray(im["cam_K"], float), (3, 3))
                    xyz = xyz_map(d, K)
                    np.save(xyz_tmp / f"{int(im['id']):06d}.npy", xyz)
                    if cfg.xyz_png:  # cv2 writes channel 0 as blue: store z, y, x reversed
                        from datagen.io.images import write_png

                        write_png(xyz_tmp / f"{int(im['id']):06d}.png", xyz_png(xyz)[..., ::-1])
                    xyz_written += 1
        _write(tmp, cfg, coco, parts_coco, refs, part_refs, ocid)
        manifest = {"refs": len(refs), "part_refs": len(part_refs), "sentences": sent_id,
                    "splits": dict(Counter(r["split"] for r in refs)),
                    "by_kind": {k: {"written": v["written"], "verified": v["kept"],
                                    "dropped_ambiguous": v["dropped"],
                                    "drop_rate": round(v["dropped"] / (v["dropped"] + v["kept"]),
                                                       4) if v["dropped"] + v["kept"] else 0.0}
                                for k, v in stats.items()},
                    "examples": examples, "config": cfg.model_dump(mode="json"),
                    "xyz": {"written": xyz_written, "no_depth": xyz_missing} if cfg.xyz else None}
        atomic_write_text(tmp / "manifest.json", json.dumps(manifest, indent=2))
    return manifest


#: the part refs' refer.py data_root, inside refer/
PARTS_ROOT = "refcoco_parts"


def refer_instances(c: dict) -> dict:
    """The COCO file as refer.py and its forks (LAVT, CRIS) read it: `segmentation` a list,
    polygons or `[rle]` (getMask indexes `segmentation[0]`)."""
    anns = [{**a, "segmentation": [a["segmentation"]]}
            if isinstance(a.get("segmentation"), dict) else a for a in c["annotations"]]
    return {**{k: c[k] for k in ("info", "licenses", "images", "categories") if k in c},
            "annotations": anns}


def _refer_root(root: Path, refs: list, coco: dict, images: Path) -> None:
    """A refer.py data_root at `root`: refs(unc).p, instances.json, `refcoco -> .` and
    images/mscoco/images/train2014 -> `images` (the output, where file_names resolve)."""
    root.mkdir(exist_ok=True)
    (root / "refs(unc).p").write_bytes(pickle.dumps(refs, protocol=2))
    atomic_write_text(root / "instances.json", json.dumps(refer_instances(coco)))
    link_file(root / "refcoco", root)
    link_file(root / "images" / "mscoco" / "images" / "train2014", images)


def _varied(queries: list[Query], n: int) -> list[Query]:
    """Up to n queries, one of each kind first (in the shuffled order), then the rest."""
    first: list[Query] = []
    rest: list[Query] = []
    seen: set[str] = set()
    for q in queries:
        (rest if q.kind in seen else first).append(q)
        seen.add(q.kind)
    return (first + rest)[:n]


def _ref(ref_id: int, ann_id: int, im: dict, cat: int, split: str, sent_id: int, text: str,
         q: Query, tid: int) -> dict:
    return {"ref_id": ref_id, "ann_id": ann_id, "image_id": im["id"], "category_id": cat,
            "split": split, "sent_ids": [sent_id], "file_name": im["file_name"],
            "sentences": [{"tokens": tokens(text), "raw": text, "sent": " ".join(tokens(text)),
                           "sent_id": sent_id}],
            "kind": q.kind, "template_id": tid,
            "anchor_ann_ids": [q.anchor] if q.anchor is not None else [],
            "relation": q.relation}


def _ocid(im: dict, o: Obj, name: str, bbox: list, text: str, q: Query) -> dict:
    return {"scene_path": im["file_name"], "instance_id": o.ann_id, "class": name,
            "sentence": text, "tokens": tokens(text), "bbox": bbox, "sentence_type": q.kind,
            "image_id": im["id"]}


def _write(tmp: Path, cfg: ReferConfig, coco: dict, parts_coco: dict | None, refs: list,
           part_refs: list, ocid: dict) -> None:
    if "refcoco" in cfg.formats:
        # refer.py: REFER(data_root, "refcoco", "unc") reads data_root/refcoco/{refs(unc).p,
        # instances.json} and images from data_root/images/mscoco/images/train2014/
        # <file_name>: links make data_root = OUT/refer (objects) and
        # OUT/refer/refcoco_parts (parts) both such roots
        _refer_root(tmp, refs, coco, tmp.parent)
        if parts_coco is not None and part_refs:
            _refer_root(tmp / PARTS_ROOT, part_refs, parts_coco, tmp.parent)
    if "ocid" in cfg.formats:
        atomic_write_text(tmp / "ocid_style.json", json.dumps(ocid))
