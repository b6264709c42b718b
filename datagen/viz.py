"""Pictures for people: mask overlays and label colourings (used by docs and `preview`)."""

from __future__ import annotations

import cv2
import numpy as np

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


def grid(images: list[np.ndarray], cols: int) -> np.ndarray:
    """Tile equally sized images row by row (blank cells filled white)."""
    h, w = images[0].shape[:2]
    rows = -(-len(images) // cols)
    canvas = np.full((rows * h, cols * w, 3), 255, np.uint8)
    for k, im in enumerate(images):
        r, c = divmod(k, cols)
        canvas[r * h:(r + 1) * h, c * w:(c + 1) * w] = im
    return canvas


#: axis colours of a frame, RGB: x red, y green, z blue
AXIS_COLORS = ((230, 25, 25), (25, 200, 25), (40, 80, 255))


def draw_axes(img: np.ndarray, T_cam: np.ndarray, K: np.ndarray, length: float,
              thickness: int = 2) -> bool:
    """Draw the frame T_cam (frame -> camera, metres) as three axes of `length` metres
    projected with K (pixel centres at integer coordinates); False when it is behind the
    camera."""
    T = np.asarray(T_cam, np.float64)
    pts = np.vstack([T[:3, 3], T[:3, 3] + T[:3, :3].T[:3] * length])  # origin, x, y, z ends
    if (pts[:, 2] <= 1e-6).any():
        return False
    uv = (pts @ np.asarray(K, np.float64).T)
    uv = uv[:, :2] / uv[:, 2:]
    o = tuple(int(round(v)) for v in uv[0])
    for k in range(3):
        end = tuple(int(round(v)) for v in uv[k + 1])
        cv2.line(img, o, end, AXIS_COLORS[k], thickness, cv2.LINE_AA)
    return True


def legend(entries: list[tuple[str, np.ndarray]], height: int, width: int = 220
           ) -> np.ndarray:
    """A white panel (height, width, 3) listing (name, colour) pairs, one per row; wider
    than `width` (up to 420 px) when a name needs it, and names cut with "..." beyond."""
    font, scale = cv2.FONT_HERSHEY_SIMPLEX, 0.4
    need = max((cv2.getTextSize(n, font, scale, 1)[0][0] for n, _ in entries), default=0)
    width = int(min(max(width, need + 32), 420))
    panel = np.full((height, width, 3), 255, np.uint8)
    row = 18
    for k, (name, c) in enumerate(entries[: max(1, (height - 6) // row)]):
        y = 6 + k * row
        cv2.rectangle(panel, (6, y), (20, y + 12), tuple(int(x) for x in c), -1)
        while len(name) > 4 and cv2.getTextSize(name, font, scale, 1)[0][0] > width - 32:
            name = name[:-4] + "..."
        cv2.putText(panel, name, (26, y + 11), font, scale, (0, 0, 0), 1, cv2.LINE_AA)
    if len(entries) > (height - 6) // row:
        cv2.putText(panel, f"... {len(entries)} in all", (6, height - 6),
                    cv2.FONT_HERSHEY_SIMPLEX, 0.4, (0, 0, 0), 1, cv2.LINE_AA)
    return panel
