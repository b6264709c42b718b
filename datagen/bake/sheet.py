"""Looking at a bake: the baked models drawn at a frame's poses (their texture looked up at
each ray's hit: albedo, no shading), and the contact sheet of real crops beside them."""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING

import numpy as np

from datagen.bake.objfile import sample_texture
from datagen.bake.observe import Cast, cast_image

if TYPE_CHECKING:
    from datagen.bake.baker import Baked
    from datagen.bake.models import Model
    from datagen.bake.sources import Frame

#: frames on the sheet, and the side of each crop (pixels)
SHEET_FRAMES, CROP = 4, 240


def textured_at(cast: Cast, k: int, uv_faces: np.ndarray, uv: np.ndarray,
                texture: np.ndarray, observed: np.ndarray | None = None
                ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(pixels (n,) flat indices where instance k was hit, their texture colours (n, 3),
    whether their texel was observed (n,)). `uv_faces`/`uv`: the UV mesh cast (same face
    order). open3d's primitive_uvs (a, b): the hit is (1 − a − b)·p0 + a·p1 + b·p2."""
    pix = np.nonzero(cast.inst.ravel() == k)[0]
    f = uv_faces[cast.prim.ravel()[pix]]
    ab = cast.uv.reshape(-1, 2)[pix].astype(np.float64)
    w = np.stack([1 - ab[:, 0] - ab[:, 1], ab[:, 0], ab[:, 1]], 1)
    tc = np.einsum("nk,nkj->nj", w, uv[f])
    col = sample_texture(texture, tc)
    obs = np.ones(len(pix), bool) if observed is None else \
        sample_texture(observed.astype(np.uint8), tc, nearest=True) > 0
    return pix, col, obs


def draw(frame: Frame, models: dict[str, Model], baked: dict[str, Baked]) -> np.ndarray:
    """(H, W, 3) uint8: the baked objects at the frame's poses, over black; other objects of
    the frame occlude in grey."""
    meshes: list[tuple[np.ndarray, np.ndarray] | None] = []
    for key in frame.objects:
        b = baked.get(key)
        m = models.get(key)
        if b is not None:
            meshes.append((b.mesh.vertices * b.model.scale + b.model.offset, b.mesh.faces))
        elif m is not None:
            meshes.append((m.placed(), m.faces))
        else:
            meshes.append(None)
    cast = cast_image(meshes, frame.poses, frame.K, frame.width, frame.height)
    img = np.zeros((frame.height * frame.width, 3), np.uint8)
    img[cast.inst.ravel() >= 0] = 90
    for k, key in enumerate(frame.objects):
        b = baked.get(key)
        if b is None:
            continue
        pix, col, _ = textured_at(cast, k, b.mesh.faces, b.mesh.uv, b.texture)
        img[pix] = col
    return img.reshape(frame.height, frame.width, 3)


def contact_sheet(frames: Sequence[Frame], rgbs: Sequence[np.ndarray],
                  models: dict[str, Model], baked: dict[str, Baked]) -> np.ndarray | None:
    """Rows of (real crop | baked render) around the baked objects, for up to SHEET_FRAMES
    frames spread over the bake's."""
    import cv2

    from datagen.viz import grid

    if not frames or not baked:
        return None
    picks = sorted(set(np.linspace(0, len(frames) - 1, min(SHEET_FRAMES, len(frames)))
                       .round().astype(int).tolist()))
    tiles = []
    for i in picks:
        fr = frames[i]
        pic = draw(fr, models, baked)
        m = pic.any(axis=2)
        if not m.any():
            continue
        ys, xs = np.nonzero(m)
        side = int(max(np.ptp(ys), np.ptp(xs)) * 1.15) + 8
        cy, cx = (ys.min() + ys.max()) // 2, (xs.min() + xs.max()) // 2
        y0, x0 = max(0, cy - side // 2), max(0, cx - side // 2)
        y1, x1 = min(fr.height, y0 + side), min(fr.width, x0 + side)
        for img, title in ((rgbs[i], f"real {fr.key}"), (pic, "baked")):
            crop = np.ascontiguousarray(img[y0:y1, x0:x1])
            s = CROP / max(crop.shape[:2])
            t = cv2.resize(crop, (max(1, int(crop.shape[1] * s)), max(1, int(crop.shape[0] * s))),
                           interpolation=cv2.INTER_AREA)
            tile = np.zeros((CROP, CROP, 3), np.uint8)
            tile[:t.shape[0], :t.shape[1]] = t
            cv2.putText(tile, title, (4, 14), cv2.FONT_HERSHEY_SIMPLEX, 0.4, (0, 0, 0), 3)
            cv2.putText(tile, title, (4, 14), cv2.FONT_HERSHEY_SIMPLEX, 0.4, (255, 255, 255), 1)
            tiles.append(tile)
    return grid(tiles, 4) if tiles else None
