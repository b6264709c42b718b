"""Mask encodings against pycocotools."""

from __future__ import annotations

import numpy as np


def test_rle_of_a_box_equals_pycocotools_on_the_full_mask():
    from datagen.masks import encode_rle, encode_rle_box

    rng = np.random.default_rng(0)
    for _ in range(500):
        h, w = (int(v) for v in rng.integers(1, 30, 2))
        m = np.zeros((h, w), bool)
        y0, x0 = int(rng.integers(0, h)), int(rng.integers(0, w))
        y1, x1 = int(rng.integers(y0 + 1, h + 1)), int(rng.integers(x0 + 1, w + 1))
        m[y0:y1, x0:x1] = rng.random((y1 - y0, x1 - x0)) < rng.random()
        assert encode_rle_box(m[y0:y1, x0:x1], x0, y0, h, w) == encode_rle(m)
    assert encode_rle_box(np.zeros((0, 0), bool), 0, 0, 4, 5) == encode_rle(np.zeros((4, 5), bool))
    for _ in range(500):  # dense masks: runs continue from a column's bottom to the next's top
        h, w = (int(v) for v in rng.integers(1, 8, 2))
        m = rng.random((h, w)) < 0.8
        ys, xs = np.nonzero(m)
        if len(ys):
            y0, x0 = ys.min(), xs.min()
            box = m[y0:ys.max() + 1, x0:xs.max() + 1]
            assert encode_rle_box(box, int(x0), int(y0), h, w) == encode_rle(m)


def test_polygons_of_thin_masks_keep_three_points():
    from datagen.masks import decode_segmentation, mask_to_polygons

    m = np.zeros((10, 12), bool)
    m[2, 3:8] = True  # a one-pixel line: its contour has 2 points
    m[7, 9] = True  # a single pixel
    polys = mask_to_polygons(m)
    assert len(polys) == 2 and all(len(p) >= 6 and len(p) % 2 == 0 for p in polys)
    back = decode_segmentation(polys, 10, 12)
    assert back[2, 3:8].all() and back[7, 9]


def test_polygons_of_diagonal_lines_are_not_empty():
    from datagen.masks import decode_segmentation, mask_to_polygons

    m = np.zeros((10, 10), bool)
    for k in range(4):
        m[2 + k, 3 + k] = True  # a diagonal staircase: a zero-area contour
    assert decode_segmentation(mask_to_polygons(m), 10, 10).any()
