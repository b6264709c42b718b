"""Pictures for people: mask overlays and label colourings (used by docs and `preview`)."""

from __future__ import annotations

import cv2
import numpy as np

from datagen.masks import decode_segmentation

PALETTE = np.array(
    [[230, 25, 75], [60, 180, 75], [255, 225, 25], [0, 130, 200], [245, 130, 48],
     [145, 30, 180], [70, 240, 240], [240, 50, 230], [210, 245, 60], [250, 190, 212],
     [0, 128, 128], [220, 190, 255], [170, 110, 40], [128, 0, 0], [170, 255, 195]],
    dtype=np.uint8,
)


def color_for(k: int) -> np.ndarray:
    return PALETTE[k % len(PALETTE)]


def overlay(rgb: np.ndarray, masks: list[np.ndarray], labels: list[str] | None = None,
            colors: list[np.ndarray] | None = None, alpha: float = 0.5) -> np.ndarray:
    """RGB (H, W, 3) with each bool mask tinted and outlined; optional text at its centre."""
    out = rgb.astype(np.float32).copy()
    for k, m in enumerate(masks):
        c = (colors[k] if colors is not None else color_for(k)).astype(np.float32)
        out[m] = (1 - alpha) * out[m] + alpha * c
    out8 = out.clip(0, 255).astype(np.uint8)
    for k, m in enumerate(masks):
        c = colors[k] if colors is not None else color_for(k)
        contours, _ = cv2.findContours(m.astype(np.uint8), cv2.RETR_EXTERNAL,
                                       cv2.CHAIN_APPROX_NONE)
        cv2.drawContours(out8, contours, -1, tuple(int(x) for x in c), 1)
        if labels and m.any():
            ys, xs = np.nonzero(m)
            org = (int(xs.mean()) - 20, int(ys.mean()))
            cv2.putText(out8, labels[k], org, cv2.FONT_HERSHEY_SIMPLEX, 0.4, (0, 0, 0), 3)
            cv2.putText(out8, labels[k], org, cv2.FONT_HERSHEY_SIMPLEX, 0.4, (255, 255, 255), 1)
    return out8


def coco_overlay(rgb: np.ndarray, coco: dict, image_id: int, names: bool = True) -> np.ndarray:
    """Overlay every annotation of `image_id` from a COCO dict (one colour per category)."""
    h, w = rgb.shape[:2]
    cats = {c["id"]: c["name"] for c in coco["categories"]}
    anns = [a for a in coco["annotations"] if a["image_id"] == image_id]
    masks = [decode_segmentation(a["segmentation"], h, w) for a in anns]
    labels = [cats[a["category_id"]] for a in anns] if names else None
    colors = [color_for(a["category_id"]) for a in anns]
    return overlay(rgb, masks, labels, colors)


def grid(images: list[np.ndarray], cols: int) -> np.ndarray:
    """Tile equally sized images row by row (blank cells filled white)."""
    h, w = images[0].shape[:2]
    rows = -(-len(images) // cols)
    canvas = np.full((rows * h, cols * w, 3), 255, np.uint8)
    for k, im in enumerate(images):
        r, c = divmod(k, cols)
        canvas[r * h:(r + 1) * h, c * w:(c + 1) * w] = im
    return canvas
