"""The posed real frames a texture is baked from: a YCB-Video video (a dataset root holding
one video, or its `data/NNNN` folder), a BOP scene (`<split>/<scene>` folder, or a BOP root
holding one scene) or a `label-icp` output (a BOP root whose dataset.json names its objects).

One source is one video: the poses of two YCB-Video videos disagree by about 1 cm, so frames
of several videos are not mixed (a root holding several is refused, naming them).
"""

from __future__ import annotations

import re
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from datagen.errors import InputError
from datagen.io.bop import is_bop, load_scene_camera, load_scene_gt
from datagen.io.readers import YcbvReader, is_ycbv
from datagen.io.values import checked_K, image_wh, read_png
from datagen.paths import read_json

#: a --frames item: N or N-M (frame numbers, inclusive)
_ITEM = re.compile(r"\s*(\d{1,9})\s*(?:-\s*(\d{1,9})\s*)?")


def parse_frames(text: str) -> list[int] | None:
    """`1-10`, `1,3,5-9` -> sorted frame numbers; "" -> None (every frame)."""
    if not text.strip():
        return None
    out: set[int] = set()
    for item in text.split(","):
        m = _ITEM.fullmatch(item)
        if m is None:
            raise InputError(f"--frames {text!r}: expected frame numbers and ranges, e.g. "
                             "1-10 or 1,3,5-9")
        a, b = int(m[1]), int(m[2] or m[1])
        if b < a or b - a > 1_000_000:
            raise InputError(f"--frames {text!r}: range {a}-{b} is empty or too long")
        out.update(range(a, b + 1))
    return sorted(out)


@dataclass
class Frame:
    """One posed frame. Poses T_cam_obj in metres, in the frame of the source's models."""

    key: str  # how messages name it, e.g. 0001/000003
    number: int  # the frame number --frames picks by
    K: np.ndarray  # (3, 3), pixel centres at integer coordinates (OpenCV)
    width: int
    height: int
    rgb: Path
    depth_m: np.ndarray | None  # (H, W) float32, 0 = no measurement
    objects: list[str]  # source object keys, one per instance
    poses: list[np.ndarray]
    visible: list[np.ndarray | None]  # the dataset's visible mask of each instance

    def read_rgb(self) -> np.ndarray:
        """(H, W, 3) uint8 RGB; the size checked against the frame's."""
        from datagen.io.images import read_image

        img = read_image(self.rgb, "colour image")
        if img.shape[:2] != (self.height, self.width):
            raise InputError(f"colour image is {img.shape[1]}x{img.shape[0]}, expected "
                             f"{self.width}x{self.height}", self.rgb)
        return np.ascontiguousarray(img[..., ::-1])


@dataclass
class Source:
    """What a bake reads: the frames, the source's object keys -> the names the models
    folder uses, and (where the source has them) its own model files, which the poses'
    frame is defined by."""

    root: Path
    kind: str  # "ycbv", "bop" or "label-icp"
    refs: list[tuple[int, object]]  # (frame number, reader reference), in frame order
    names: dict[str, str]  # object key -> model name (YCB-Video class, or obj_NNNNNN)
    own_models: dict[str, tuple[Path, float]]  # key -> (mesh, metres per unit)
    _reader: object = None

    def read(self, ref: object) -> Frame:
        return self._reader.read(ref)  # type: ignore[attr-defined]


def open_source(path: Path) -> Source:
    p = Path(path)
    if not p.is_dir():
        raise InputError("source not found (a YCB-Video video or root, a BOP scene or a "
                         "label-icp output)", p)
    if is_ycbv(p):
        return _ycbv(p, None)
    if list(p.glob("*-meta.mat")) and is_ycbv(p.parent.parent):
        return _ycbv(p.parent.parent, p.name)
    if (p / "scene_gt.json").is_file():
        return _bop(p.parent.parent, p.parent.name, p.name)
    if is_bop(p):
        scenes = sorted({s.parent for s in p.glob("*/*/scene_gt.json")})
        if len(scenes) > 1:
            names = ", ".join(str(s.relative_to(p)) for s in scenes[:4])
            raise InputError(f"holds {len(scenes)} scenes ({names}"
                             f"{', ...' if len(scenes) > 4 else ''}): bake from one scene "
                             "folder (poses of different scenes need not line up)", p)
        s = scenes[0]
        return _bop(p, s.parent.name, s.name)
    raise InputError("not a YCB-Video root or video folder (NNNNNN-meta.mat), a BOP scene "
                     "(scene_gt.json) nor a label-icp output", p)


class _YcbvFrames:
    def __init__(self, root: Path) -> None:
        self.reader = YcbvReader(root, mat_fields=("poses", "cls_indexes", "intrinsic_matrix",
                                                   "factor_depth"))

    def read(self, ref: object) -> Frame:
        fr = self.reader.read(ref)  # type: ignore[arg-type]
        return Frame(fr.ref.key, fr.ref.im_id, fr.K, fr.width, fr.height,
                     self.reader.root / fr.rgb, fr.depth_m, fr.objects, fr.poses,
                     list(fr.visible))


def _ycbv(root: Path, video: str | None) -> Source:
    frames = _YcbvFrames(root)
    refs = [r for r in frames.reader.frames() if video is None or r.key.split("/")[0] == video]
    videos = sorted({r.key.split("/")[0] for r in refs})
    if len(videos) > 1:
        raise InputError(f"holds {len(videos)} videos ({', '.join(videos[:4])}"
                         f"{', ...' if len(videos) > 4 else ''}): bake from one video folder "
                         "(data/NNNN); the GT poses of two videos disagree by ~1 cm", root)
    if not refs:
        raise InputError("no frames (NNNNNN-meta.mat)", root / "data" / (video or ""))
    keys = frames.reader.object_keys()
    own = {}
    for k in keys:
        try:
            own[k] = (frames.reader.model(k).mesh, 1.0)
        except InputError:
            pass  # the dataset's own models folder may be absent: --models defines the frame
    src = Source(root, "ycbv", [(r.im_id, r) for r in refs], {k: k for k in keys}, own)
    src._reader = frames
    return src


class _BopFrames:
    def __init__(self, scene: Path) -> None:
        self.scene = scene
        self.cams = load_scene_camera(scene / "scene_camera.json")
        self.gt = load_scene_gt(scene / "scene_gt.json")

    def read(self, ref: object) -> Frame:
        im = int(ref)  # type: ignore[call-overload]
        sd = self.scene
        if im not in self.cams:
            raise InputError(f"image {im} missing from scene_camera.json",
                             sd / "scene_camera.json")
        rgb = next((q for sub in ("rgb", "gray") for ext in ("png", "jpg", "tif")
                    if (q := sd / sub / f"{im:06d}.{ext}").is_file()), None)
        if rgb is None:
            raise InputError(f"colour image of image {im} missing (rgb/{im:06d}.png|jpg)", sd)
        w, h = image_wh(rgb, "colour")
        cam = self.cams[im]
        K = checked_K(cam.K, w, h, f"{sd / 'scene_camera.json'}: image {im}: cam_K")
        dp = sd / "depth" / f"{im:06d}.png"
        depth = read_png(dp, "depth", (h, w), np.uint16).astype(np.float32) * \
            np.float32(cam.depth_scale / 1000.0) if dp.is_file() else None
        objects, poses, visible = [], [], []
        for gi, g in enumerate(self.gt.get(im, [])):
            objects.append(str(g.obj_id))
            poses.append(g.T_cam_obj)
            mp = sd / "mask_visib" / f"{im:06d}_{gi:06d}.png"
            visible.append(read_png(mp, "mask_visib", (h, w)) > 0 if mp.is_file() else None)
        return Frame(f"{sd.name}/{im:06d}", im, K, w, h, rgb, depth, objects, poses, visible)


def _bop(root: Path, split: str, scene: str) -> Source:
    frames = _BopFrames(root / split / scene)
    refs: list[tuple[int, object]] = [(im, im) for im in sorted(frames.gt)]
    if not refs:
        raise InputError("no frames in scene_gt.json", frames.scene / "scene_gt.json")
    ids = sorted({g.obj_id for gts in frames.gt.values() for g in gts})
    names = {str(i): f"obj_{i:06d}" for i in ids}
    kind = "bop"
    man = root / "dataset.json"
    if man.is_file():  # a label-icp output names its objects
        data = read_json(man, "dataset.json")
        objs = data.get("objects") if isinstance(data, dict) else None
        if isinstance(data, dict) and isinstance(objs, dict) and data.get("tool") == "datagen":
            for name, o in objs.items():
                oid = o.get("obj_id") if isinstance(o, dict) else None
                if isinstance(oid, int) and str(oid) in names:
                    names[str(oid)] = str(name)
                    kind = "label-icp"
    own = {str(i): (root / "models" / f"obj_{i:06d}.ply", 0.001) for i in ids
           if (root / "models" / f"obj_{i:06d}.ply").is_file()}
    src = Source(root, kind, refs, names, own)
    src._reader = frames
    return src


def pick(src: Source, wanted: Sequence[int] | None) -> list[tuple[int, object]]:
    """The references of the frames `wanted` (all where None), each one present."""
    if wanted is None:
        return list(src.refs)
    have = {n: r for n, r in src.refs}
    missing = [n for n in wanted if n not in have]
    if missing:
        lo, hi = min(have), max(have)
        raise InputError(f"--frames: frame {missing[0]} is not in the source (its frames: "
                         f"{lo}..{hi}, {len(have)} in all)", src.root)
    return [(n, have[n]) for n in wanted]
