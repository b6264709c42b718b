"""One image of an output with its labels drawn — masks coloured by class, part or
affordance with a legend, boxes, and object or part frames as axes projected with the
image's K: what `datagen show` writes and `datagen report`'s contact sheet tiles. Reads
only the output's COCO files and images, so it works on every command's output."""

from __future__ import annotations

from pathlib import Path
from typing import Literal

import cv2
import numpy as np

from datagen.errors import InputError
from datagen.io.outputs import read_view, read_view_image
from datagen.masks import decode_segmentation, segmentation_problem
from datagen.viz import color_for, draw_axes, overlay
from datagen.viz import legend as legend_panel

View = Literal["objects", "parts", "affordances"]


def render_image(out: Path, image_id: int | None = None, view: View = "objects",
                 poses: bool = False, boxes: bool = True, legend: bool = True) -> np.ndarray:
    """The picture of one image (RGB uint8): the overlay and, at its right, the legend."""
    out = Path(out)
    data = read_view(out, view)
    images = {im["id"]: im for im in data["images"] if isinstance(im, dict)}
    if not images:
        raise InputError(f"coco/{view}.json has no images", out)
    if image_id is None:
        image_id = min(images)
    if image_id not in images:
        raise InputError(f"--image {image_id}: no such image id in coco/{view}.json (ids "
                         f"{min(images)}..{max(images)})", out)
    im = images[image_id]
    rgb = read_view_image(out, im, out)
    h, w = rgb.shape[:2]
    cats = {c["id"]: c for c in data["categories"] if isinstance(c, dict)}
    anns = [a for a in data["annotations"] if isinstance(a, dict) and
            a.get("image_id") == image_id]
    masks, colors = [], []
    for a in anns:
        bad = segmentation_problem(a.get("segmentation"), h, w)
        if bad:
            raise InputError(f"annotation {a.get('id')}: {bad}", out)
        masks.append(decode_segmentation(a["segmentation"], h, w))
        colors.append(color_for(int(a["category_id"])))
    pic = overlay(rgb, masks, colors=colors, alpha=0.45)
    if boxes:
        for a, c in zip(anns, colors, strict=True):
            x, y, bw, bh = (float(v) for v in a["bbox"])
            cv2.rectangle(pic, (int(round(x)), int(round(y))),
                          (int(round(x + bw)) - 1, int(round(y + bh)) - 1),
                          tuple(int(v) for v in c), 1)
    if poses:
        _draw_poses(pic, im, anns, masks, view, out)
    if not legend:
        return pic
    used = sorted({int(a["category_id"]) for a in anns})
    entries = [(str(cats.get(k, {}).get("name", k)), color_for(k)) for k in used]
    title = f"{view}: image {image_id}, {len(anns)} masks"
    panel = legend_panel([(title, np.array([255, 255, 255]))] + entries, max(h, 120))
    canvas = np.full((max(h, 120), w + panel.shape[1], 3), 255, np.uint8)
    canvas[:h, :w] = pic
    canvas[:, w:] = panel
    return canvas


def _draw_poses(pic: np.ndarray, im: dict, anns: list[dict], masks: list[np.ndarray],
                view: View, out: Path) -> None:
    """Object frames (objects view) or part frames (parts view) as axes, each about a
    quarter of its mask's size."""
    key = {"objects": "T_cam_obj", "parts": "T_cam_part"}.get(view)
    if key is None:
        raise InputError(f"--poses draws object or part frames: the {view} view has no poses "
                         "(an affordance is a union of parts); use --view objects or parts",
                         out)
    K = im.get("cam_K")
    if not isinstance(K, list) or len(K) != 9:
        raise InputError(f"--poses needs camera matrices (cam_K): coco/{view}.json has none "
                         f"for image {im.get('id')}", out)
    Km = np.asarray(K, np.float64).reshape(3, 3)
    for a, m in zip(anns, masks, strict=True):
        T = a.get(key)
        if T is None:
            continue
        T = np.asarray(T, np.float64)
        z = float(T[2, 3])
        if z <= 0:
            continue
        length = 0.25 * np.sqrt(max(int(m.sum()), 1)) * z / Km[0, 0]
        draw_axes(pic, T, Km, length)
