"""Scores from per-frame pixel counts (so any subset of frames can be scored again from the
JSON), the printed table, the markdown table, the comparison of two runs, and the figure of
real predictions."""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np

AFFORDANCES = 9  # ids 1..9 (datagen/data/affordances.yaml); 0 = background


def affordance_names() -> dict[int, str]:
    from datagen.specs.affordances import affordance_names as names

    return names()


def frame_counts(pred: np.ndarray, truth: np.ndarray, task: str) -> dict:
    """objects: intersection and union of the object masks; affordances: per affordance id
    1..9 intersection, union and truth pixels, and the object masks' (any affordance)."""
    if task == "objects":
        return {"i": int((pred & truth).sum()), "u": int((pred | truth).sum())}
    ids = np.arange(1, AFFORDANCES + 1)[:, None, None]
    p, t = pred[None] == ids, truth[None] == ids
    po, to = pred > 0, truth > 0
    return {"i": (p & t).sum((1, 2)).tolist(), "u": (p | t).sum((1, 2)).tolist(),
            "g": t.sum((1, 2)).tolist(), "oi": int((po & to).sum()),
            "ou": int((po | to).sum())}


def score(counts: list[dict], task: str) -> tuple[float, dict[str, float]]:
    """Pooled over the frames: IoU (objects), or mIoU over the affordances present in the
    truth with each one's IoU (a class only predicted lowers the others' IoU through their
    unions, as in the usual mIoU)."""
    if task == "objects":
        return sum(c["i"] for c in counts) / max(sum(c["u"] for c in counts), 1), {}
    i, u, g = (np.sum([c[k] for c in counts], 0) for k in ("i", "u", "g"))
    names = affordance_names()
    per = {names[k + 1]: float(i[k] / u[k]) for k in range(AFFORDANCES) if g[k] > 0}
    return (float(np.mean(list(per.values()))) if per else float("nan")), per


def stats(values: list[float]) -> str:
    return f"{np.mean(values):.3f} ± {np.std(values):.3f}"


def report(res: dict) -> list[str]:
    """The printed lines of one configuration."""
    seeds, clips = res["seeds"], list(res["rule"])
    metric = "IoU" if res["task"] == "objects" else "mIoU"
    lines = [f"\n{res['label']}: {len(seeds)} seeds x {res['steps']} steps, "
             f"{res['train_frames']} training frames; real test frames "
             f"{res['test_frames'] or 'all'}; render {res['render']}",
             f"  textures: {res['textures']}"]
    if res.get("bake_frames"):
        lines.append(f"  baked from frames {res['bake_frames']} of the same clips: a texture "
                     "baked there carries that clip's lighting, which flatters the score")
    rule = "height rule (> 2 cm)" if res["task"] == "objects" else \
        f"height rule (> 2 cm) as '{res['rule_class']}'"
    lines.append(f"  {rule}: " + ", ".join(f"{c} {v:.3f}" for c, v in res["rule"].items())
                 + f"; mean {np.mean(list(res['rule'].values())):.3f}")
    for c in clips:
        lines.append(f"  U-Net {metric} clip {c}: {stats([s['clips'][c] for s in seeds])}")
    lines.append(f"  U-Net real {metric} (mean of clips): "
                 f"{stats([s['real'] for s in seeds])}")
    if res["task"] == "affordances":
        for name in seeds[0]["per_affordance"]:
            lines.append(f"    {name:<11} IoU (all clips): "
                         f"{stats([s['per_affordance'].get(name, 0.0) for s in seeds])}")
        lines.append("    objects as any affordance, IoU: "
                     f"{stats([s['object_iou'] for s in seeds])}")
    lines.append(f"  held-out synthetic {metric}: {stats([s['held_out'] for s in seeds])}")
    return lines


def markdown(results: list[dict]) -> list[str]:
    """One table row per configuration: mean ± std over seeds, per clip means."""
    clips = list(results[0]["rule"])
    out = ["| configuration | real (mean ± std) | " + " | ".join(clips)
           + " | height rule | held-out synthetic | seeds |",
           "|---|---|" + "---|" * len(clips) + "---|---|---|"]
    for r in results:
        s = r["seeds"]
        per = " | ".join(f"{np.mean([x['clips'][c] for x in s]):.3f}" for c in clips)
        out.append(f"| {r['label']} | {stats([x['real'] for x in s])} | {per} | "
                   f"{np.mean(list(r['rule'].values())):.3f} | "
                   f"{np.mean([x['held_out'] for x in s]):.3f} | {len(s)} |")
    for r in results:
        if r["task"] == "affordances":
            s = r["seeds"]
            out += ["", f"{r['label']}, IoU per affordance (all clips' test frames pooled):",
                    "", "| affordance | IoU |", "|---|---|"]
            out += [f"| {name} | {stats([x['per_affordance'].get(name, 0.0) for x in s])} |"
                    for name in s[0]["per_affordance"]]
            out.append(f"| objects (any affordance) | {stats([x['object_iou'] for x in s])} |")
    if any(r.get("bake_frames") for r in results):
        out += ["", "Textures baked from frames of the same clips carry those clips' lighting, "
                "which flatters the score."]
    return out


def _results(path: Path) -> list[dict]:
    data = json.loads(path.read_text())
    return data["matrix"] if "matrix" in data else [data]


def compare(a: Path, b: Path) -> list[str]:
    """Two runs' configurations side by side (matched by label), with the difference."""
    before, after = _results(a), _results(b)
    lines = [f"| configuration ({a.name} / {b.name}) | {a.name} | {b.name} | difference |",
             "|---|---|---|---|"]
    used: set[int] = set()
    for r in before:
        # the same label, else the same row (input/preset task: textures flat -> baked)
        match = next((k for k, x in enumerate(after) if k not in used and
                      x["label"] == r["label"]), None)
        if match is None:
            match = next((k for k, x in enumerate(after) if k not in used and
                          x["row"] == r["row"]), None)
        if match is not None:
            used.add(match)
        lines.append(_compare_line(r, after[match] if match is not None else None))
    lines += [_compare_line(None, x) for k, x in enumerate(after) if k not in used]
    for task in ("objects", "affordances"):
        orders = [" > ".join(x["label"] for x in sorted(
            (x for x in res if x["task"] == task),
            key=lambda x: -np.mean([s["real"] for s in x["seeds"]]))) for res in (before, after)]
        if orders[0] or orders[1]:
            lines += [f"\n{task}, best first:", f"  {a.name}: {orders[0]}",
                      f"  {b.name}: {orders[1]}"]
    return lines


def _compare_line(a: dict | None, b: dict | None) -> str:
    vals = [[s["real"] for s in r["seeds"]] if r is not None else None for r in (a, b)]
    diff = f"{np.mean(vals[1]) - np.mean(vals[0]):+.3f}" if vals[0] and vals[1] else "–"
    labels = [r["label"] for r in (a, b) if r is not None]
    name = labels[0] if len(set(labels)) == 1 else " / ".join(labels)
    return f"| {name} | " + " | ".join(stats(v) if v else "–" for v in vals) + f" | {diff} |"


# --- figure ---------------------------------------------------------------------------------

TILE = (240, 180)  # width, height of one frame in the figure


def _tile(colour: np.ndarray, pred: np.ndarray, truth: np.ndarray, task: str,
          show_truth: bool = False) -> np.ndarray:
    """A real frame with the prediction: objects green where found, red false positive,
    blue missed; affordances in their class colour where right, red where wrong or false,
    blue where missed (`show_truth`: the truth's classes instead)."""
    from datagen.viz import color_for

    img = cv2.resize(colour, TILE, interpolation=cv2.INTER_AREA).astype(np.float64)
    p, t = (cv2.resize(m.astype(np.uint8), TILE, interpolation=cv2.INTER_NEAREST)
            for m in (pred, truth))
    if task == "objects":
        paint = [((p > 0) & (t > 0), (0, 200, 0)), ((p > 0) & (t == 0), (230, 0, 0)),
                 ((p == 0) & (t > 0), (0, 60, 255))]
    elif show_truth:
        paint = [(t == k, color_for(k)) for k in range(1, AFFORDANCES + 1)]
    else:
        paint = [((p == t) & (t == k), color_for(k)) for k in range(1, AFFORDANCES + 1)]
        paint += [((p > 0) & (p != t), (230, 0, 0)), ((p == 0) & (t > 0), (0, 60, 255))]
    for m, c in paint:
        img[m] = 0.45 * img[m] + 0.55 * np.asarray(c, np.float64)[:3]
    return img.astype(np.uint8)


def figure_row(res: dict, shown: dict[str, list]) -> np.ndarray:
    """One captioned row for a configuration: the best and the worst clip (mean over seeds),
    two test frames each for objects, one frame (truth, prediction) each for affordances.
    `shown`: per clip [(colour, pred, truth)] of the first seed."""
    means = {c: np.mean([s["clips"][c] for s in res["seeds"]]) for c in res["rule"]}
    ranked = sorted(means, key=lambda c: (-means[c], c))
    best, worst = ranked[0], ranked[-1]
    tiles = []
    for clip in (best, worst):
        fr = shown[clip]
        if res["task"] == "objects":
            tiles += [_tile(*fr[k], "objects") for k in (0, len(fr) // 2)]
        else:
            k = len(fr) // 2
            tiles += [_tile(*fr[k], "affordances", show_truth=True),
                      _tile(*fr[k], "affordances")]
    bar = np.full((22, TILE[0] * len(tiles), 3), 255, np.uint8)
    text = (f"{res['label']}: best clip {best} {means[best]:.2f}, worst {worst} "
            f"{means[worst]:.2f}" + ("  (each: truth | prediction)"
                                     if res["task"] == "affordances" else ""))
    cv2.putText(bar, text, (6, 16), cv2.FONT_HERSHEY_SIMPLEX, 0.45, (0, 0, 0), 1,
                cv2.LINE_AA)
    return np.concatenate([bar, np.concatenate(tiles, 1)], 0)


def write_figure(path: Path, rows: list[np.ndarray]) -> None:
    legend = np.full((22, rows[0].shape[1], 3), 255, np.uint8)
    cv2.putText(legend, "objects: green found, red false positive, blue missed; affordances: "
                "class colour right, red wrong class, blue missed", (6, 16),
                cv2.FONT_HERSHEY_SIMPLEX, 0.42, (0, 0, 0), 1, cv2.LINE_AA)
    width = max(r.shape[1] for r in rows)
    rows = [np.pad(r, ((0, 0), (0, width - r.shape[1]), (0, 0)), constant_values=255)
            for r in [legend[:, :width], *rows]]
    path.parent.mkdir(parents=True, exist_ok=True)
    cv2.imwrite(str(path), np.concatenate(rows, 0)[..., ::-1])
