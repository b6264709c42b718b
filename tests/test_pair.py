"""`--preset pair`: the PR twin shows the distractors in PR materials (household: plain
colours, wood, metal, cloth), the DR twin in random ones; labels stay the twins' own."""

from __future__ import annotations

import numpy as np

from datagen.geometry.se3 import make_T
from datagen.scene.config import RenderConfig
from datagen.scene.world import setup, shade_scene


def test_the_pr_twin_has_no_random_texture_distractor(tmp_path):
    cfg = RenderConfig(preset="pair", width=80, height=60)
    ctx = setup({"render": cfg.model_dump(mode="json"), "mask_format": "rle"}, tmp_path)
    models = [ctx.models["mallet"]]
    dist = ctx.distractors  # each kind once
    poses = [make_T(np.eye(3), np.array([0.3 * k, 0.0, 0.1])) for k in range(1 + len(dist))]
    first = 1 + len(ctx.models["mallet"].parts)  # the geometries after the object's parts
    seen = {"pr": set(), "dr": set()}
    for seed in range(12):
        for style in ("pr", "dr"):
            shade, _ = shade_scene(ctx, np.random.default_rng(seed), style == "pr", models,
                                   dist, poses)
            # the distractors' geometries follow the object's parts (one per part each)
            geoms = shade._geoms[first - 1:first - 1 + sum(len(m.parts) for m in dist)]
            seen[style] |= {g.material.name for g in geoms}
    ctx.close()
    assert not any(n.startswith("distractor") for n in seen["pr"]), seen["pr"]
    assert {"distractor-colour", "distractor-pattern"} <= seen["dr"]
