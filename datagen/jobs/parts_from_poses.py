"""`datagen parts-from-poses`: part masks, affordance masks and part poses from object poses.

Per frame: render every object of the frame at its pose in one z-buffered pass (the frame's
own K and size), with one link per part; keep a part pixel only where the dataset's own
visible mask of that object agrees (YCB-Video -label.png, BOP mask_visib) and, optionally,
where the rendered depth is not behind the measured depth by more than delta (BOP rule).
Part poses are T_cam_part = T_cam_obj @ T_obj_part for every part, visible or not.
"""

from __future__ import annotations

import hashlib
import json
import logging
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from datagen.errors import InputError
from datagen.geometry.camera import Camera, ray_lengths
from datagen.io.coco import part_categories
from datagen.io.dataset import finish
from datagen.io.formats import Format
from datagen.io.frame import Frame, write_frame
from datagen.io.images import BackgroundWriter
from datagen.io.label_images import label_images
from datagen.io.readers import FrameData, FrameRef, Reader, ycbv_stem
from datagen.io.ycbv import part_poses, write_compat
from datagen.labels.raycast import RayLabeler
from datagen.labels.records import FrameRecord, MaskFormat, SkippedRecord
from datagen.labels.view import ViewObjects, label_view
from datagen.paths import atomic_write_text, files_digest, link_file, relative_to
from datagen.poses.dataset import (
    Models,
    PfpConfig,
    dataset_catalog,
    has_spec,
    open_dataset,
    prepare,
    select_frames,
)
from datagen.poses.specmap import SpecIndex
from datagen.poses.visibility import depth_test
from datagen.run.job import INPUT_DIGEST
from datagen.run.runner import Backend, Job, LocalBackend, run_job
from datagen.run.seeds import Streams

log = logging.getLogger(__name__)


def output_files(layout: str, split: str, ref: FrameRef) -> dict[str, str]:
    """Per-frame output paths (relative to --out), mirroring the dataset tree."""
    if layout == "ycbv":
        b = ycbv_stem(ref)
        return {"part_label": f"{b}-part_label.png",
                "affordance_label": f"{b}-affordance_label.png",
                "parts": f"{b}-parts.json",
                "compat_obj_part_label": f"{b}-obj_part_label.png",
                "compat_aff_label": f"{b}-aff_label.png",
                "compat_meta": f"{b}-meta.mat"}
    b = f"{split}/{ref.scene_id:06d}"
    return {"part_label": f"{b}/part_label/{ref.im_id:06d}.png",
            "affordance_label": f"{b}/affordance_label/{ref.im_id:06d}.png"}


@dataclass
class Context:
    cfg: PfpConfig
    out: Path
    reader: Reader
    frames: list[FrameRef]
    models: Models
    renderer: Any  # a pybullet Renderer, only for labeler "render" (imported only then)
    mask_format: MaskFormat
    formats: list[Format]
    labeler: RayLabeler = field(default_factory=RayLabeler)
    writer: BackgroundWriter = field(default_factory=BackgroundWriter)
    obj_part_ids: dict[tuple[int, int], int] = field(default_factory=dict)
    skip_bad: bool = False
    #: read frame i + 1 on a helper thread while frame i's labels are written (1 worker:
    #: the items come in order). Its PNG decoding and hashing release the GIL.
    prefetch: bool = False
    _rays: dict = field(default_factory=dict)
    _next: tuple[int, Future] | None = None
    _reads: ThreadPoolExecutor | None = None

    def read(self, index: int) -> tuple[FrameData, str]:
        """Frame `index` and its input digest (InputError as the reader raises it)."""
        if not self.prefetch:
            return _read(self.cfg, self.reader, self.frames[index])
        if self._reads is None:
            self._reads = ThreadPoolExecutor(1, thread_name_prefix="datagen-reader")
        ahead, self._next = self._next, None
        fut = ahead[1] if ahead is not None and ahead[0] == index else \
            self._reads.submit(_read, self.cfg, self.reader, self.frames[index])
        return fut.result()

    def read_ahead(self, index: int) -> None:
        """Start reading frame `index` + 1 (after the ray casts of `index`, which keep both
        cores busy: the rest of a frame is mostly one thread's)."""
        if self._reads is not None and index + 1 < len(self.frames):
            self._next = (index + 1, self._reads.submit(_read, self.cfg, self.reader,
                                                        self.frames[index + 1]))

    def ray_norm(self, K: np.ndarray, w: int, h: int) -> np.ndarray:
        """|ray| per pixel for z = 1: turns z differences into distances along the ray."""
        k = (tuple(K.reshape(-1)), w, h)
        if k not in self._rays:
            self._rays = {k: ray_lengths(K, w, h).astype(np.float32)}
        return self._rays[k]

    def close(self) -> None:
        self.writer.close()
        if self._reads is not None:
            self._reads.shutdown(cancel_futures=True)
        if self.renderer is not None:
            self.renderer.close()


def _formats(layout: str) -> list[str]:
    """COCO always; for a BOP dataset also the BOP part extension (scene_gt_parts.json)."""
    return ["coco", "bop"] if layout == "bop" else ["coco"]


def setup(config: dict, out: Path) -> Context:
    cfg = PfpConfig.model_validate(config["pfp"])
    reader, frames, index = prepare(cfg)
    # labels only: flat colours render faster than textures; no per-frame format files
    # (the dataset has its own masks and scene files)
    renderer = None
    if cfg.labeler == "render":
        from datagen.render.pybullet_backend import Renderer

        renderer = Renderer(backend=cfg.renderer, textures=False)
    ctx = Context(cfg, Path(out), reader, frames, Models(index, reader), renderer,
                  config["mask_format"], [], skip_bad=bool(config.get("_skip_bad")),
                  prefetch=bool(config.get("_prefetch")))
    ctx.obj_part_ids = {(c["object_id"], c["part_id"]): c["id"]
                        for c in part_categories(dataset_catalog(reader, index))}
    return ctx


def _iou(a: np.ndarray, b: np.ndarray) -> float:
    inter = int(np.count_nonzero(a & b))  # (count_nonzero: ~10x a bool sum)
    u = int(np.count_nonzero(a)) + int(np.count_nonzero(b)) - inter
    return inter / u if u else 1.0


def _read(cfg: PfpConfig, reader: Reader, ref: FrameRef) -> tuple[FrameData, str]:
    """A frame, its colour image decoded whole (read ahead on the reader's thread): the
    output's COCO names it, and a truncated PNG had been labelled and linked, its output
    then failing validate."""
    import cv2

    from datagen.io.images import read_image

    fr = reader.read(ref)
    read_image(Path(cfg.dataset) / fr.rgb, "colour image", cv2.IMREAD_UNCHANGED)
    return fr, fr.digest(cfg.depth_test_mm is not None)


def work(ctx: Context, index: int, streams: Streams) -> FrameRecord | SkippedRecord:
    cfg, ref = ctx.cfg, ctx.frames[index]
    try:
        fr, digest = ctx.read(index)
        models = [ctx.models.get(k) for k in fr.objects]
    except InputError as e:
        if ctx.skip_bad:
            return {"index": index, "frame": ref.key, "skipped": e.line()}
        raise InputError(f"{e.problem} (frame {ref.key}; --skip-bad skips such frames)",
                         e.where) from None
    cam = Camera(fr.K, fr.width, fr.height)
    objects = ViewObjects(models, fr.poses, fr.K, fr.width, fr.height)
    # rays: exact at part edges, amodal masks included; or pybullet's render
    view = label_view(ctx.labeler, objects) if ctx.renderer is None else label_view(
        ctx.labeler, objects, ctx.renderer.render_instances(cam, models, fr.poses)[0],
        rasterized=True)
    ctx.read_ahead(index)
    out = view.out
    drawn = out.instance > 0
    depth_report = None
    keep = list(fr.visible)
    if cfg.depth_test_mm is not None and fr.depth_m is not None:
        ok, depth_report = depth_test(fr.depth_m, out.depth,
                                      drawn & np.logical_or.reduce(fr.visible)
                                      if fr.visible else drawn, cfg.depth_test_mm,
                                      ctx.ray_norm(fr.K, fr.width, fr.height))
        keep = [v & ok for v in keep]
    labels = view.instances(keep)
    files = output_files(ctx.reader.layout, ctx.reader.split, ref)
    rec_files = {"rgb": fr.rgb, "part_label": files["part_label"],
                 "affordance_label": files["affordance_label"]}
    if ctx.reader.layout == "ycbv":
        rec_files["parts"] = files["parts"]
    depth_scale = float(fr.meta.get("depth_scale", 1.0))
    frame = Frame(index, ref.scene_id, ref.im_id, cam, labels, rec_files, ctx.reader.split,
                  depth_scale=depth_scale)
    # the label images are encoded on the writer's thread while the rest is done here
    rec = write_frame(ctx.out, frame, ctx.formats, ctx.mask_format, ctx.writer)
    if ctx.reader.layout == "ycbv":
        atomic_write_text(ctx.out / files["parts"], json.dumps(
            part_poses(fr, labels, models, ctx.obj_part_ids, depth_report), indent=1))
        if cfg.ycbv_compat:
            _, aff_img = label_images(labels, (fr.height, fr.width))
            write_compat(ctx.out, files, fr, labels, ctx.obj_part_ids, aff_img)
    # the colour image, linked at the same relative path in --out: every file_name of the
    # COCO views resolves from --out (a loader needs one root)
    link_file(ctx.out / fr.rgb, Path(cfg.dataset) / fr.rgb)
    rec.update({"frame": ref.key, "depth_test": depth_report,
                "dataset_mask_iou": [_iou(out.instance == i + 1, v)
                                     for i, v in enumerate(fr.visible)],
                "models": {k: {"mesh": str(relative_to(m.mesh_path, Path(cfg.dataset))),
                               "digest": m.digest}
                           for k, m in zip(fr.objects, models, strict=True)}})
    rec_any: dict = rec  # type: ignore[assignment] # the run layer's key, not a frame field
    rec_any[INPUT_DIGEST] = digest
    ctx.writer.wait()  # every file of the frame is on disk before its done record
    return rec


class Summary:
    """What `dataset.json` says about the frames: counts, depth test, mask agreement."""

    def __init__(self) -> None:
        self.frames = self.labelled = self.tested = 0
        self.depth = {"px_tested": 0, "px_missing_depth": 0, "px_removed": 0}
        self.iou_sum, self.iou_n, self.iou_min = 0.0, 0, 1.0
        self.models: dict[str, dict] = {}

    def add(self, r: dict) -> None:
        self.frames += 1
        if "skipped" in r:
            return
        self.labelled += 1
        if r.get("depth_test"):
            self.tested += 1
            for k in self.depth:
                self.depth[k] += r["depth_test"][k]
        for x in r.get("dataset_mask_iou", []):
            self.iou_sum, self.iou_n, self.iou_min = self.iou_sum + x, self.iou_n + 1, \
                min(self.iou_min, x)
        self.models.update(r.get("models", {}))

    def as_dict(self) -> dict:
        return {"frames": self.frames, "frames_labelled": self.labelled,
                "frames_skipped": self.frames - self.labelled,
                # frames untested: no depth image (or --no-depth-test); pixels without a
                # depth measurement keep their labels and are counted in px_missing_depth
                "depth_test": {"frames_tested": self.tested,
                               "frames_untested": self.labelled - self.tested, **self.depth},
                "dataset_mask_iou": {"mean": self.iou_sum / self.iou_n if self.iou_n else None,
                                     "min": self.iou_min if self.iou_n else None},
                "models": dict(sorted(self.models.items()))}


def preflight(reader: Reader, frames: list[FrameRef], index: SpecIndex) -> None:
    """Fail before anything is written on what can be checked up front: every BOP obj_id
    has a spec and a model; the first frame reads and its models load."""
    for oid, where in sorted(getattr(reader, "ids_in_gt", {}).items()):
        try:
            reader.model(str(oid))
        except InputError as e:
            raise InputError(f"{e.problem} ({e.where})", where) from None
        index.spec_for(str(oid))
    first = reader.read(frames[0])
    models = Models(index, reader)
    for k in dict.fromkeys(first.objects):
        models.get(k)


def run_parts_from_poses(cfg: PfpConfig, out: Path, workers: int = 1, resume: bool = False,
        overwrite: bool = False,
                         mask_format: MaskFormat = "rle", skip_bad: bool = False,
                         command: str = "datagen parts-from-poses",
                         backend: Backend | None = None) -> dict:
    # everything that can be checked before a frame is written, is checked here
    reader, frames, index = prepare(cfg)
    cfg = cfg.model_copy(update={"layout": reader.layout, "split": reader.split})
    if cfg.ycbv_compat and reader.layout != "ycbv":
        raise InputError("--ycbv-compat needs a YCB-Video layout dataset")
    catalog = dataset_catalog(reader, index)
    if not skip_bad:
        preflight(reader, frames, index)
    pfp = cfg.model_dump(mode="json")
    # the specs, the dataset's models they split and the frame list: --resume refuses a run
    # whose inputs changed (frame files are not hashed: 100k+ of them)
    models = []
    for k in reader.object_keys():
        if has_spec(index, k):
            try:
                models.append(reader.model(k).mesh)
            except InputError:  # a model no frame uses may be missing
                continue
    inputs = {"specs": index.digest(), "models": files_digest(models, content=True),
              "frames": hashlib.sha256("\n".join(f.key for f in frames).encode()
                                       ).hexdigest()[:16]}
    config = {"pfp": pfp, "inputs": inputs, "mask_format": mask_format,
              "_skip_bad": skip_bad,
              # in order only in this process (a pool or Ray hands items out as they come)
              "_prefetch": backend.workers <= 1 if isinstance(backend, LocalBackend)
              else backend is None and workers <= 1}
    job = Job(name="parts-from-poses", out=Path(out), seed=0, n_items=len(frames),
              config=config, setup=setup, work=work, unit="frames",
              inputs=(Path(cfg.specs), *((Path(cfg.id_map),) if cfg.id_map else ()),
                      *models),
              datasets=(Path(cfg.dataset),), item_digest=item_digest)
    with run_job(job, backend or LocalBackend(workers), resume, overwrite) as (records, stats):
        summary = Summary()
        specs = {e.name: {"id": e.obj_id, "spec": index.by_name[e.name][0].name,
                          "spec_digest": _file_digest(index.by_name[e.name][0])}
                 for e in catalog}
        manifest = finish(Path(out), records, catalog, specs, command, None,
                          pfp, reader.split if reader.layout == "bop" else "",
                          _formats(reader.layout),
                          extra=lambda: {"layout": reader.layout,
                                         "specs_digest": index.digest(),
                                         "id_map": index.table_source or None,
                                         "summary": summary.as_dict()},
                          observers=[summary.add],
                          scene_files=("scene_gt_parts",) if reader.layout == "bop" else (),
                          source=Path(cfg.dataset), contiguous_ids=cfg.contiguous_ids)
    manifest["run"] = stats  # timings vary: returned, not written (reruns stay byte-identical)
    return manifest


_PREPARED: dict[str, tuple[Reader, list[FrameRef]]] = {}


def item_digest(config: dict, index: int) -> str:
    """The input digest of frame `index` as work() stores it ("" for a frame that cannot
    be read: it is done again)."""
    cfg = PfpConfig.model_validate(config["pfp"])
    key = json.dumps(config["pfp"], sort_keys=True)
    if key not in _PREPARED:
        reader = open_dataset(cfg)
        _PREPARED.clear()
        _PREPARED[key] = reader, select_frames(reader.frames(), cfg.frames)
    reader, frames = _PREPARED[key]
    try:
        return reader.read(frames[index]).digest(cfg.depth_test_mm is not None)
    except (InputError, IndexError):
        return ""


def _file_digest(p: Path) -> str:
    return hashlib.sha256(p.read_bytes()).hexdigest()[:16]
