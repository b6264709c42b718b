"""Referring expressions from one labelled view, verified.

Kinds:
- class: a name of the object's spec (`names:`), when no other object in the view answers
  to that name;
- attribute: the colour word of the object's visible pixels (mean colour in CIE Lab, nearest
  entry of COLOURS) with a name, only when the name alone does not single it out and the
  colour does;
- location: where its mask's centroid lies in the image (left / right / top / bottom /
  middle); described only beyond a margin (the outer thirds, the central third), verified
  with the looser bands of LOOSE, so an object of the same name near the border makes it
  ambiguous;
- relation: to an anchor whose name occurs once in the view, from the 3D centres in the
  camera frame (left of, right of, in front of, behind: the direction from the anchor within
  45° − DEAD_DEG of the axis; on top of: higher by ON_TOP_RISE along `up` and within
  ON_TOP_REACH across it; next to: within NEXT_TO of it; verified within 45° and with the
  distances LOOSEN times more lenient); closest to / farthest from the camera among the
  objects of its name, Sr3D's rule: d1 + 0.2 m < d2 (d_max − 0.2 m > the second farthest);
- part: a part of an object already singled out ("the handle of the red mallet").

A candidate is a Query; `select` runs it over all the view's objects (also those below the
visibility threshold, which are never targets or anchors) and it is kept when it selects
exactly its target.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

#: the colour vocabulary, as sRGB 0-255 (named by their CSS-like prototypes)
COLOURS = {"red": (200, 30, 35), "orange": (240, 130, 30), "yellow": (235, 215, 50),
           "green": (50, 150, 60), "blue": (40, 80, 200), "purple": (120, 60, 160),
           "pink": (235, 140, 180), "brown": (120, 75, 40), "black": (25, 25, 25),
           "gray": (128, 128, 128), "white": (240, 240, 240)}
#: location: described beyond THIRD of the image from the centre line; verified with LOOSE
THIRD, LOOSE = 1 / 3, 0.4
DEAD_DEG = 10.0
NEXT_TO = 0.12  # m
ON_TOP_RISE, ON_TOP_REACH = 0.02, 0.06  # m
LOOSEN = 1.25  # verification: distances this much more lenient
SR3D_MARGIN = 0.2  # m
WHERE = {"left": "on the left", "right": "on the right", "top": "at the top",
         "bottom": "at the bottom", "middle": "in the middle"}
RELATIONS = {"left": "to the left of", "right": "to the right of", "front": "in front of",
             "behind": "behind", "on_top": "on top of", "next_to": "next to",
             "closest": "closest to the camera", "farthest": "farthest from the camera"}
KINDS = ("class", "attribute", "location", "relation", "part")


def lab(rgb: np.ndarray) -> np.ndarray:
    """CIE Lab (D65) of sRGB 0-255 colours, (..., 3)."""
    c = np.asarray(rgb, float) / 255.0
    c = np.where(c > 0.04045, ((c + 0.055) / 1.055) ** 2.4, c / 12.92)
    M = np.array([[0.4124, 0.3576, 0.1805], [0.2126, 0.7152, 0.0722],
                  [0.0193, 0.1192, 0.9505]])
    xyz = c @ M.T / np.array([0.95047, 1.0, 1.08883])
    f = np.where(xyz > (6 / 29) ** 3, np.cbrt(xyz), xyz / (3 * (6 / 29) ** 2) + 4 / 29)
    return np.stack([116 * f[..., 1] - 16, 500 * (f[..., 0] - f[..., 1]),
                     200 * (f[..., 1] - f[..., 2])], -1)


_VOCAB = {k: lab(np.array(v)) for k, v in COLOURS.items()}


_WORDS = list(_VOCAB)
_VOCAB_LAB = np.stack([_VOCAB[k] for k in _WORDS])
COLOUR_SAMPLE = 4096  # pixels a colour word is taken from (evenly spaced)


def colour_name(pixels_rgb: np.ndarray) -> str:
    """The colour word of the dominant visible material: each pixel's nearest vocabulary
    colour (ΔE, CIE76), then the most frequent word. A mean over the mask would mix a red
    handle with a grey shaft into "brown"; the mode keeps "red". Ties go to the word first
    in the vocabulary."""
    px = np.asarray(pixels_rgb, float).reshape(-1, 3)
    if len(px) > COLOUR_SAMPLE:
        px = px[np.linspace(0, len(px) - 1, COLOUR_SAMPLE).round().astype(int)]
    d = np.linalg.norm(lab(px)[:, None, :] - _VOCAB_LAB[None], axis=2)
    votes = np.bincount(d.argmin(1), minlength=len(_WORDS))
    return _WORDS[int(votes.argmax())]


@dataclass
class Obj:
    ann_id: int
    names: list[str]  # the spec's names, lower case
    centroid: tuple[float, float]  # mask centroid, as a share of the image width / height
    centre: np.ndarray  # 3D centre in the camera frame, metres
    colour: str
    visible: bool  # at or above --min-visible: may be a target or an anchor
    parts: dict[str, int] = field(default_factory=dict)  # part name -> part annotation id


@dataclass(frozen=True)
class Query:
    name: str
    colour: str | None = None
    where: str | None = None
    relation: str | None = None
    anchor: int | None = None  # ann_id
    anchor_name: str | None = None

    @property
    def kind(self) -> str:
        if self.relation:
            return "relation"
        if self.where:
            return "location"
        return "attribute" if self.colour else "class"


def _band(o: Obj, where: str, lim: float) -> bool:
    """In the outer band `lim` wide (a share of the image) on that side."""
    x, y = o.centroid
    return {"left": x < lim, "right": x > 1 - lim, "top": y < lim,
            "bottom": y > 1 - lim}[where]


def _direction(target: Obj, anchor: Obj, rel: str, up: np.ndarray, loose: bool) -> bool:
    """Whether `rel` holds from the anchor to the target: strictly (to describe it: within
    45° − DEAD_DEG of the axis, the distances as set) or loosely (to verify: within 45°,
    distances LOOSEN times more lenient), so that a near-tie is found ambiguous."""
    v = target.centre - anchor.centre
    f = LOOSEN if loose else 1.0
    if rel == "next_to":
        return bool(np.linalg.norm(v) < NEXT_TO * f)
    if rel == "on_top":
        rise = float(v @ up)
        across = float(np.linalg.norm(v - rise * up))
        return rise > ON_TOP_RISE / f and across < ON_TOP_REACH * f
    axis = {"left": [-1, 0, 0], "right": [1, 0, 0], "front": [0, 0, -1],
            "behind": [0, 0, 1]}[rel]
    h = v - (v @ up) * up  # in the plane across `up`
    a = np.asarray(axis, float)
    a = a - (a @ up) * up
    if np.linalg.norm(h) < 1e-6 or np.linalg.norm(a) < 1e-6:
        return False
    cos = float(h @ a / (np.linalg.norm(h) * np.linalg.norm(a)))
    return cos > np.cos(np.radians(45.0 if loose else 45.0 - DEAD_DEG))


def select(q: Query, objs: list[Obj], up: np.ndarray, loose: bool = True) -> list[int]:
    """The ann_ids of the view's objects that answer to `q` (loose: the verification
    thresholds, beyond which a near-tie counts as a second answer)."""
    lim = LOOSE if loose else THIRD
    out = [o for o in objs if q.name in o.names]
    if q.colour:
        out = [o for o in out if o.colour == q.colour]
    if q.where:
        if q.where == "middle":
            out = [o for o in out if max(abs(o.centroid[0] - 0.5), abs(o.centroid[1] - 0.5))
                   < (1 / 6 if not loose else 0.25)]
        else:
            out = [o for o in out if _band(o, q.where, lim)]
    if q.relation in ("closest", "farthest"):
        d = {o.ann_id: float(np.linalg.norm(o.centre)) for o in out}
        if not d:
            return []
        order = sorted(d, key=d.get, reverse=q.relation == "farthest")  # type: ignore[arg-type]
        best = order[0]
        margin = SR3D_MARGIN
        rivals = [k for k in order[1:] if abs(d[k] - d[best]) <= margin]
        return [best, *rivals]
    if q.relation:
        anchor = next(o for o in objs if o.ann_id == q.anchor)
        out = [o for o in out if o.ann_id != anchor.ann_id and
               _direction(o, anchor, q.relation, up, loose)]
    return [o.ann_id for o in out]


def candidates(target: Obj, objs: list[Obj], up: np.ndarray) -> list[Query]:
    """Every query of each object kind that describes the target (strict thresholds)."""
    out: list[Query] = []
    for name in target.names:
        out.append(Query(name))
        out.append(Query(name, colour=target.colour))
        for where in WHERE:
            q = Query(name, where=where)
            if target.ann_id in select(q, [target], up, loose=False):
                out.append(q)
        same = [o for o in objs if name in o.names]
        if len(same) >= 2:
            for rel in ("closest", "farthest"):
                q = Query(name, relation=rel)
                sel = select(q, objs, up, loose=False)
                if sel == [target.ann_id]:
                    out.append(q)
        for a in objs:
            if a.ann_id == target.ann_id or not a.visible:
                continue
            for aname in a.names:
                if sum(aname in o.names for o in objs) != 1 or aname in target.names:
                    continue  # an anchor's name must occur once in the view
                for rel in ("left", "right", "front", "behind", "on_top", "next_to"):
                    if _direction(target, a, rel, up, loose=False):
                        out.append(Query(name, relation=rel, anchor=a.ann_id,
                                         anchor_name=aname))
    return out


def verified(target: Obj, objs: list[Obj], up: np.ndarray) -> tuple[list[Query], dict]:
    """The candidates that select exactly the target, and per kind how many were dropped.
    An attribute query is kept only where its name alone is ambiguous (the colour must be
    what separates the target)."""
    kept, dropped = [], {k: 0 for k in KINDS}
    for q in candidates(target, objs, up):
        ok = select(q, objs, up) == [target.ann_id]
        if ok and q.kind == "attribute":
            ok = select(Query(q.name), objs, up) != [target.ann_id]
            if not ok:
                continue  # not needed: not an expression of its own, not a drop
        if ok:
            kept.append(q)
        else:
            dropped[q.kind] += 1
    return kept, dropped


def phrase(q: Query, template: str, part: str | None = None, of: str | None = None) -> str:
    """The sentence of a query through a template ({name}, {color}, {where}, {relation},
    {anchor}, {part}, {object}); for a part `of` is the object's phrase."""
    rel = RELATIONS.get(q.relation or "", "")
    text = template.format(name=q.name, object=of or q.name, color=q.colour or "",
                           where=WHERE.get(q.where or "", ""), relation=rel,
                           anchor=q.anchor_name or "", part=part or "")
    return " ".join(text.split())


def tokens(sentence: str) -> list[str]:
    import re

    return re.findall(r"[a-z0-9]+(?:'[a-z]+)?", sentence.lower())
