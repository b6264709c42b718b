"""The labelling chain, written once: from one camera view's objects (and, where a renderer
drew them, its render) to the instance labels every writer takes.

    rays or render -> part edges settled by rays (a rasterizer's) -> amodal silhouettes
    (each object alone, or completed by rays) -> widened beyond the image -> instance labels

`ViewObjects` holds a view's objects as one container of equal-length fields (as
detectron2's `Instances` does): instance i (value i + 1 of a label render) is model i at
pose i. The commands (render, demo, parts-from-poses, label-icp, sample-dataset) call
`label_view` and differ only in where the render comes from.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from datagen.labels.amodal import AmodalCompleter
from datagen.labels.instances import Amodal, InstanceLabel, instance_labels
from datagen.render.output import RenderOutput
from datagen.specs.load import ObjectModel


@dataclass(frozen=True)
class ViewObjects:
    """One view's objects: `models[i]` at `T_cam_objs[i]` (object in camera, metres), seen
    by the pinhole camera `K` at `width` x `height`."""

    models: tuple[ObjectModel, ...]
    T_cam_objs: tuple[np.ndarray, ...]
    K: np.ndarray
    width: int
    height: int

    def __init__(self, models: Sequence[ObjectModel], T_cam_objs: Sequence[np.ndarray],
                 K: np.ndarray, width: int, height: int) -> None:
        if len(models) != len(T_cam_objs):
            raise ValueError(f"{len(models)} models but {len(T_cam_objs)} poses")
        object.__setattr__(self, "models", tuple(models))
        object.__setattr__(self, "T_cam_objs", tuple(np.asarray(T) for T in T_cam_objs))
        object.__setattr__(self, "K", np.asarray(K))
        object.__setattr__(self, "width", int(width))
        object.__setattr__(self, "height", int(height))

    def __len__(self) -> int:
        return len(self.models)


@dataclass
class LabelledView:
    """A view with its joint labels (`out`: instance, part, depth; colour where a renderer
    drew it) and each object's amodal silhouette, widened beyond the image."""

    objects: ViewObjects
    out: RenderOutput
    amodal: list[Amodal]

    def instances(self, keep: Sequence[np.ndarray | None] | None = None
                  ) -> list[InstanceLabel]:
        """The instance labels (`keep[i]`, when given, is ANDed into instance i's masks: a
        dataset's own visible mask, a depth test)."""
        return instance_labels(self.out, self.objects.models, self.objects.T_cam_objs,
                               self.amodal, keep)


def label_view(labeler: AmodalCompleter, objects: ViewObjects,
               out: RenderOutput | None = None, *, rasterized: bool = False,
               alone: Sequence[RenderOutput] | None = None) -> LabelledView:
    """The chain for one view.

    - `out` None: the labeler casts the rays itself (a `RayLabeler`): labels and amodal
      extents, exact at part edges;
    - `out` from rays through the pixel centres (render's shader): the amodal silhouettes
      are completed by rays;
    - `out` from a rasterizer (`rasterized`): the pixels on part boundaries are first given
      the part a ray through their centre hits (in place); the amodal silhouettes come from
      `alone` (each object rendered alone, its part edges settled too) or from rays.
    """
    K, w, h = objects.K, objects.width, objects.height
    models, Ts = objects.models, objects.T_cam_objs
    if out is None:
        label = getattr(labeler, "label", None)
        if label is None:
            raise TypeError("label_view without a render needs a RayLabeler")
        out, amodal = label(models, Ts, K, w, h)
    else:
        if rasterized:
            labeler.settle_part_edges(out, models, Ts, K)
        if alone is not None:
            if len(alone) != len(objects):
                raise ValueError(f"{len(alone)} renders alone for {len(objects)} objects")
            for a, m, T in zip(alone, models, Ts, strict=True):
                if rasterized:
                    labeler.settle_part_edges(a, [m], [T], K)
            amodal = [Amodal.from_render(a, len(m.parts))
                      for a, m in zip(alone, models, strict=True)]
        else:
            amodal = labeler.complete(out, models, Ts, K)
    return LabelledView(objects, out, labeler.widen(amodal, models, Ts, K, w, h))
