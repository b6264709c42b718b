"""`datagen eval poses GT PRED`: ADD, ADD-S, AUC and < 2 cm per object and per part, with the
YCB-Video toolbox's conventions; optionally BOP 2019's MSSD and MSPD recalls.

Ground truth is read with the parts-from-poses readers: a YCB-Video tree (`-meta.mat`), a
BOP tree (render, demo and label-icp outputs are BOP trees too), or a parts-from-poses
output (its source dataset, recorded in its dataset.json). Part poses of the truth are
T_cam_obj · T_obj_part from the spec split on the dataset's own mesh: the numbers COCO's
`T_cam_part` and BOP's `scene_gt_parts.json` hold.
"""

from __future__ import annotations

import json
from collections import defaultdict
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from datagen.errors import InputError
from datagen.eval import metrics
from datagen.eval.bop_matching import BopTargets, greedy_matches
from datagen.eval.predictions import Prediction, label_icp_video, read_predictions
from datagen.geometry.mesh import diameter as mesh_diameter
from datagen.io.readers import FrameData, FrameRef, Reader, open_reader
from datagen.io.values import read_points
from datagen.paths import decimal, read_json, specs_dir
from datagen.poses.specmap import SpecIndex, load_dataset_model
from datagen.specs.load import ObjectModel

#: --symmetric densefusion: the objects DenseFusion's YCB-Video evaluation scores by ADD-S
DENSEFUSION_SYMMETRIC = ("024_bowl", "036_wood_block", "051_large_clamp",
                         "052_extra_large_clamp", "061_foam_brick")
#: --symmetric bop: BOP's ycbv models_info symmetries add these
BOP_SYMMETRIC = DENSEFUSION_SYMMETRIC + ("002_master_chef_can", "025_mug", "040_large_marker")

FIELDS = ("add_mean_mm", "adds_mean_mm", "add_auc", "adds_auc", "add_lt2cm", "adds_lt2cm",
          "add_or_adds_auc", "add_or_adds_lt2cm")


@dataclass
class Points:
    """What the metrics move: the object's points (YCB-Video's points.xyz when the model
    folder has it, else the mesh vertices) and each part's vertices in the part's frame."""
    name: str
    obj: np.ndarray
    parts: dict[int, tuple[str, np.ndarray, np.ndarray]]  # part id -> (name, pts, T_obj_part)
    symmetric: bool
    syms: list[np.ndarray]
    diameter: float
    renderer: metrics.DepthRenderer | None = None  # for VSD (--bop only)


@dataclass
class Errors:
    add: list[float] = field(default_factory=list)  # metres, inf = missed
    adds: list[float] = field(default_factory=list)
    symmetric: bool = False
    #: BOP: correct matches per threshold (MSSD, MSPD; VSD per tau x theta) and targets
    tp_mssd: np.ndarray = field(default_factory=lambda: np.zeros(len(metrics.BOP_MSSD_TAU)))
    tp_mspd: np.ndarray = field(default_factory=lambda: np.zeros(len(metrics.BOP_MSPD_TAU)))
    tp_vsd: np.ndarray = field(default_factory=lambda: np.zeros(
        (len(metrics.BOP_VSD_TAU), len(metrics.BOP_VSD_THETA))))
    targets: int = 0
    vsd_targets: int = 0  # the targets in frames with depth

    def add_bop(self, other: Errors) -> None:
        self.tp_mssd += other.tp_mssd
        self.tp_mspd += other.tp_mspd
        self.tp_vsd += other.tp_vsd
        self.targets += other.targets
        self.vsd_targets += other.vsd_targets

    def summary(self, bop: bool) -> dict:
        add, adds = np.asarray(self.add), np.asarray(self.adds)
        best = adds if self.symmetric else add
        out = {"n": len(add), "missed": int(np.isinf(add).sum()), "symmetric": self.symmetric,
               "add_mean_mm": _mean_mm(add), "adds_mean_mm": _mean_mm(adds),
               "add_auc": 100 * metrics.vocap(add), "adds_auc": 100 * metrics.vocap(adds),
               "add_lt2cm": 100 * metrics.below(add), "adds_lt2cm": 100 * metrics.below(adds),
               "add_or_adds_auc": 100 * metrics.vocap(best),
               "add_or_adds_lt2cm": 100 * metrics.below(best)}
        if bop:
            n = max(self.targets, 1)
            mssd = 100 * float(np.mean(self.tp_mssd / n))
            mspd = 100 * float(np.mean(self.tp_mspd / n))
            out.update(bop_targets=self.targets, mssd_recall=mssd, mspd_recall=mspd)
            if self.vsd_targets:
                vsd = 100 * float(np.mean(self.tp_vsd / self.vsd_targets))
                out.update(vsd_recall=vsd, vsd_n=self.vsd_targets,
                           bop_ar=(vsd + mssd + mspd) / 3)
        return {k: (round(v, 4) if isinstance(v, float) else v) for k, v in out.items()}


def _mean_mm(e: np.ndarray) -> float | None:
    """Mean over the instances that were predicted (misses are counted in `missed`)."""
    f = e[np.isfinite(e)]
    return float(f.mean() * 1000) if f.size else None


def symmetric_names(mode: str, models: dict[str, ObjectModel]) -> set[str]:
    if mode == "auto":
        return {n for n, m in models.items() if m.spec.symmetry.type != "none"}
    if mode == "densefusion":
        return set(DENSEFUSION_SYMMETRIC)
    if mode == "bop":
        return set(BOP_SYMMETRIC)
    if mode == "none":
        return set()
    return {s.strip() for s in mode.split(",") if s.strip()}


def gt_reader(gt: Path, split: str) -> tuple[Reader, Path]:
    """The reader of the ground truth, and where COCO image ids are looked up."""
    from datagen.capture.truth import CaptureTruthReader, is_capture_truth

    gt = Path(gt)
    if is_capture_truth(gt):  # sample-dataset --layout capture: truth.json
        return CaptureTruthReader(gt), gt
    man = gt / "dataset.json"
    try:
        return open_reader(gt, "auto", split), gt
    except InputError as e:
        if not man.is_file():
            raise
        problem = e
    src = read_json(man, "dataset.json")
    source = src.get("source_dataset_abs") if isinstance(src, dict) else None
    if not isinstance(source, str) or not source:
        raise problem  # a dataset of its own (with a dataset.json): what is wrong with it
    if not Path(source).is_dir():
        raise InputError(f"a parts-from-poses output whose source dataset {source} is no "
                         "longer there (its poses are read from it)", gt)
    return open_reader(Path(source), "auto", split), gt


def _coco_ids(root: Path) -> dict[int, tuple[int, int]]:
    p = root / "coco" / "objects.json"
    if not p.is_file():
        return {}
    from datagen.io.coco import read_coco

    data = read_coco(p, need_images=False)
    out = {}
    for im in data["images"]:
        if "scene_id" in im and "im_id" in im:
            ids = im["scene_id"], im["im_id"]
            if not all(isinstance(v, int) and not isinstance(v, bool) for v in ids):
                raise InputError(f"image {im['id']}: scene_id and im_id must be integers", p)
            out[im["id"]] = ids
    return out


def _points(model: ObjectModel, mesh_path: Path, symmetric: bool, bop: bool) -> Points:
    xyz = mesh_path.parent / "points.xyz"
    obj = read_points(xyz) if xyz.is_file() else np.asarray(model.mesh.vertices)
    parts = {}
    for p in model.parts:
        v = np.asarray(model.mesh.vertices)[np.unique(model.mesh.faces[p.face_ids])]
        Tpo = np.linalg.inv(p.T_obj_part)
        parts[p.id] = (p.name, v @ Tpo[:3, :3].T + Tpo[:3, 3], p.T_obj_part)
    s = model.spec.symmetry
    diameter = mesh_diameter(model.mesh)  # as models_info.json and bop_toolkit
    return Points(model.name, obj, parts, symmetric,
                  metrics.symmetries(s.type, s.transforms, s.axis, s.offset), diameter,
                  metrics.DepthRenderer(model.mesh.vertices, model.mesh.faces) if bop else None)


def evaluate_poses(gt: Path, pred: Path, parts: bool = False, symmetric: str = "auto",
                   split: str = "", specs: Path | None = None, bop: bool = False) -> dict:
    reader, coco_root = gt_reader(gt, split)
    preds = read_predictions(pred)
    frames = reader.frames()
    video = label_icp_video(Path(pred))
    if video is not None:  # a label-icp run of one video is scored on that video
        videos = sorted({r.key.split("/")[0] for r in frames})
        frames = [r for r in frames if r.key.split("/")[0] == video]
        if not frames:
            raise InputError(f"the predictions are a label-icp run of video {video}, which the "
                             f"ground truth {reader.root} does not hold (its videos: "
                             f"{', '.join(videos[:8])}{', ...' if len(videos) > 8 else ''})",
                             pred)
    index = SpecIndex(Path(specs) if specs else specs_dir(), reader.layout, reader.root.name)
    by_pos = {(r.scene_id, r.im_id): r for r in frames}
    by_key = {r.key: r for r in frames}
    coco = _coco_ids(coco_root)
    keys = reader.object_keys()

    def frame_of(p: Prediction, k: int) -> FrameRef | None:
        if p.frame_key is not None:
            return by_key.get(p.frame_key)
        if p.frame_index is not None:
            return frames[p.frame_index] if p.frame_index < len(frames) else None
        if p.image_id is not None:
            if p.image_id not in coco:
                raise InputError(f"prediction {k}: image_id {p.image_id} is not a COCO image "
                                 f"of the ground truth", pred)
            return by_pos.get(coco[p.image_id])
        return by_pos.get((int(p.scene_id or 0), int(p.im_id or 0)))

    def key_of(p: Prediction, k: int) -> str:
        o = p.obj
        if reader.layout == "bop":
            oid = o if isinstance(o, int) else decimal(o)
            if oid is not None and str(oid) in keys:
                return str(oid)
            for kk in keys:
                if index.spec_for(kk)[1].name == o:
                    return kk
        else:
            if isinstance(o, int):
                if 1 <= o <= len(keys):
                    return keys[o - 1]
            elif o in keys:
                return o
        raise InputError(f"prediction {k}: object {o!r} is not an object of the ground truth",
                         pred)

    grouped: dict[tuple[str, str], list[Prediction]] = defaultdict(list)
    unmatched = 0
    for k, p in enumerate(preds):
        ref = frame_of(p, k)
        if ref is None:
            unmatched += 1
            continue
        grouped[(ref.key, key_of(p, k))].append(p)
    if preds and unmatched == len(preds):  # every pose would be scored missed: not a score
        raise InputError(f"none of the {len(preds)} predictions is of a frame of the ground "
                         f"truth {reader.root} ({len(frames)} frames, e.g. {frames[0].key}): "
                         "are they of another dataset or split?", pred)

    models: dict[str, ObjectModel] = {}
    pts: dict[str, Points] = {}
    names: dict[str, str] = {}
    per_obj: dict[str, Errors] = defaultdict(Errors)
    per_part: dict[str, Errors] = defaultdict(Errors)
    sym_mode = symmetric
    targets = BopTargets(reader)
    for ref in frames:
        fr = reader.read(ref)
        for key in dict.fromkeys(fr.objects):
            if key not in names:
                spec_path, spec = index.spec_for(key)
                m = load_dataset_model(index, reader, key)
                models[spec.name], names[key] = m, spec.name
        for key in dict.fromkeys(fr.objects):
            name = names[key]
            if name not in pts:
                sym = symmetric_names(sym_mode, {name: models[name]})
                pts[name] = _points(models[name], reader.model(key).mesh, name in sym, bop)
            P = pts[name]
            gts = [T for o, T in zip(fr.objects, fr.poses, strict=True) if o == key]
            cand = grouped.get((ref.key, key), [])
            for p in cand:
                if p.part_id is not None and p.part_id not in P.parts:
                    raise InputError(f"a prediction for {name} in frame {ref.key} has part_id "
                                     f"{p.part_id!r}: {name}'s parts are "
                                     f"{sorted(P.parts) or 'none'}", pred)
            obj_preds = sorted((p for p in cand if p.part_id is None), key=lambda p: -p.score)
            matched = _match(P, gts, [p.T for p in obj_preds])
            if bop:
                is_target = targets.valid(ref, fr.objects, key)
                _score_bop(per_obj[name], P, [T for T, t in zip(gts, is_target, strict=True)
                                              if t], [p.T for p in obj_preds], fr)
            for T_gt, T_est in zip(gts, matched, strict=True):
                per_obj[name].symmetric = P.symmetric
                _score(per_obj[name], P.obj, T_gt, T_est)
                if not parts:
                    continue
                for pid, (pname, ppts, T_op) in P.parts.items():
                    own = [p.T for p in cand if p.part_id == pid]
                    T_pe = _closest(own, T_gt @ T_op) if own else \
                        (None if T_est is None else T_est @ T_op)
                    e = per_part[f"{name}/{pname}"]
                    _score(e, ppts, T_gt @ T_op, T_pe)
    if not per_obj:
        raise InputError("the ground truth has no object instances to score", reader.root)
    listed = symmetric_names(sym_mode, models) if sym_mode not in ("auto", "densefusion",
                                                                    "bop", "none") else set()
    known = set(models)
    for okey in keys:  # also the dataset's objects that no scored frame holds
        try:
            known.add(index.spec_for(okey)[1].name)
        except InputError:
            known.add(okey)
    unknown = sorted(listed - known)
    if unknown:
        raise InputError(f"--symmetric names {', '.join(map(repr, unknown))}, not an object of "
                         f"the ground truth ({', '.join(sorted(known))})")
    report = {"poses": {"per_object": {n: e.summary(bop) for n, e in sorted(per_obj.items())},
                        "mean": _mean([e.summary(bop) for e in per_obj.values()],
                                      _pooled(per_obj.values()) if bop else None),
                        "frames": len(frames), "predictions": len(preds),
                        "predictions_not_in_ground_truth": unmatched,
                        "symmetric": sorted(symmetric_names(sym_mode, models)),
                        **({"bop_targets": targets.source} if bop else {})}}
    if parts:
        report["poses"]["per_part"] = {n: e.summary(False) for n, e in sorted(per_part.items())}
        report["poses"]["mean_parts"] = _mean([e.summary(False) for e in per_part.values()])
    return report


def _mean(rows: list[dict], pooled: dict | None = None) -> dict:
    """The mean row: ADD(-S) figures averaged over the objects (as the YCB-Video toolbox
    reports them); with `pooled`, the BOP recalls pooled over all targets of all objects,
    as bop_toolkit's eval_bop19_pose.py computes AR (not a mean over objects)."""
    out: dict = {}
    for k in (*FIELDS, "mssd_recall", "mspd_recall", "vsd_recall", "bop_ar"):
        vals = [r[k] for r in rows if r.get(k) is not None]
        if vals:
            out[k] = round(float(np.mean(vals)), 4)
    if pooled:
        out.update({k: v for k, v in pooled.items() if k in BOP_FIELDS})
    return out


BOP_FIELDS = ("bop_targets", "mssd_recall", "mspd_recall", "vsd_recall", "vsd_n", "bop_ar")


def _pooled(errors: Iterable[Errors]) -> dict:
    """The BOP recalls over every target of every object together."""
    allx = Errors()
    for e in errors:
        allx.add_bop(e)
    return allx.summary(True)


def _match(P: Points, gts: list[np.ndarray], ests: list[np.ndarray]) -> list[np.ndarray | None]:
    """One estimate per true instance: the best-scored one for a single instance; for
    several, the assignment with the least ADD-S (Hungarian) over as many of the
    best-scored estimates."""
    if not ests:
        return [None] * len(gts)
    if len(gts) == 1:
        return [ests[0]]
    from scipy.optimize import linear_sum_assignment

    ests = ests[:len(gts)]
    cost = np.array([[metrics.adds(P.obj, g, e) for e in ests] for g in gts])
    rows, cols = linear_sum_assignment(cost)
    out: list[np.ndarray | None] = [None] * len(gts)
    for r, c in zip(rows, cols, strict=True):
        out[r] = ests[c]
    return out


def _vsd(P: Points, T_gt: np.ndarray, T_est: np.ndarray | None, K: np.ndarray,
         depth: np.ndarray) -> np.ndarray:
    """VSD at each BOP tau on the window both poses project into (1 everywhere: a miss)."""
    if T_est is None or P.renderer is None:
        return np.ones(len(metrics.BOP_VSD_TAU))
    h, w = depth.shape
    a, b = P.renderer.window(T_gt, K, w, h), P.renderer.window(T_est, K, w, h)
    box = (min(a[0], b[0]), min(a[1], b[1]), max(a[2], b[2]), max(a[3], b[3]))
    d_gt, d_est = P.renderer.depth(T_gt, K, box), P.renderer.depth(T_est, K, box)
    return metrics.vsd(d_est, d_gt, depth[box[1]:box[3], box[0]:box[2]], P.diameter)


def _closest(ests: list[np.ndarray], T_gt: np.ndarray) -> np.ndarray:
    return min(ests, key=lambda T: float(np.linalg.norm(T[:3, 3] - T_gt[:3, 3])))


def _score(e: Errors, pts: np.ndarray, T_gt: np.ndarray, T_est: np.ndarray | None) -> None:
    if T_est is None:
        e.add.append(np.inf)
        e.adds.append(np.inf)
        return
    e.add.append(metrics.add(pts, T_gt, T_est))
    e.adds.append(metrics.adds(pts, T_gt, T_est))


def _score_bop(e: Errors, P: Points, gts: list[np.ndarray], ests: list[np.ndarray],
               fr: FrameData) -> None:
    """BOP'19 for one object in one frame, as bop_toolkit scores it: the targets `gts`
    (k of them), the k best-scored estimates, MSSD, MSPD (and with depth VSD) of each
    estimate against each target, matched greedily per threshold."""
    k = len(gts)
    if k == 0:
        return
    ests = ests[:k]
    e.targets += k
    if fr.depth_m is not None:
        e.vsd_targets += k
    if not ests:
        return
    mssd = np.array([[metrics.mssd(P.obj, T_gt, T, P.syms) / P.diameter for T_gt in gts]
                     for T in ests])
    mspd = np.array([[metrics.mspd(P.obj, T_gt, T, P.syms, fr.K) * 640.0 / fr.width
                      for T_gt in gts] for T in ests])
    e.tp_mssd += greedy_matches(mssd, metrics.BOP_MSSD_TAU)
    e.tp_mspd += greedy_matches(mspd, metrics.BOP_MSPD_TAU)
    if fr.depth_m is not None and P.renderer is not None:
        vsd = np.array([[_vsd(P, T_gt, T, fr.K, fr.depth_m) for T_gt in gts] for T in ests])
        for t in range(len(metrics.BOP_VSD_TAU)):
            e.tp_vsd[t] += greedy_matches(vsd[:, :, t], metrics.BOP_VSD_THETA)


def write_report(report: dict, out: Path | None) -> None:
    if out is not None:
        from datagen.paths import atomic_write_text

        atomic_write_text(Path(out), json.dumps(report, indent=2, sort_keys=True))


def print_table(poses: dict, console) -> None:  # noqa: ANN001 - rich Console
    """The report as Markdown tables (objects, then parts)."""
    cols = [("n", "n"), ("missed", "missed"), ("ADD mm", "add_mean_mm"),
            ("ADD-S mm", "adds_mean_mm"), ("ADD AUC", "add_auc"), ("ADD-S AUC", "adds_auc"),
            ("ADD(-S) AUC", "add_or_adds_auc"), ("ADD<2cm", "add_lt2cm"),
            ("ADD-S<2cm", "adds_lt2cm")]
    if any("mssd_recall" in r for r in poses["per_object"].values()):
        cols += [("AR_MSSD", "mssd_recall"), ("AR_MSPD", "mspd_recall")]
    if any("vsd_recall" in r for r in poses["per_object"].values()):
        cols += [("AR_VSD", "vsd_recall"), ("AR", "bop_ar")]

    def fmt(v: object) -> str:
        return "-" if v is None else f"{v:.2f}" if isinstance(v, float) else str(v)

    for title, rows, mean in (("object", poses["per_object"], poses["mean"]),
                              ("part", poses.get("per_part", {}), poses.get("mean_parts", {}))):
        if not rows:
            continue
        console.print(f"| {title} | " + " | ".join(c for c, _ in cols) + " |")
        console.print("|---" * (len(cols) + 1) + "|")
        for name, r in rows.items():
            console.print(f"| {name} | " + " | ".join(fmt(r.get(k)) for _, k in cols) + " |")
        console.print("| **mean** | " + " | ".join(fmt(mean.get(k)) if k in mean else ""
                                                 for _, k in cols) + " |")
        console.print("")
