"""`datagen report`: a static HTML dataset card of an output folder.

The card (`index.html` and its PNG figures in one folder, no scripts, no network) shows:
- how many instances each object, part and affordance has (from the COCO files);
- histograms of visibility (`visib_fract`) and instance size (the square root of the mask
  area, in pixels);
- camera coverage: for `render`, the yaw, pitch and distance it drew (dataset.json); for
  outputs with object poses, the viewpoint in each object's frame (azimuth, elevation,
  distance of the camera);
- scene content, for `render`: the share of each image labelled objects cover and the
  unlabelled clutter per scene;
- a contact sheet of images with their object masks;
- the manifest: command, version, seed and the rest of dataset.json.
Plots are drawn with matplotlib (Agg backend).
"""

from __future__ import annotations

import html
import json
from collections import Counter
from pathlib import Path

import cv2
import numpy as np

from datagen.errors import InputError
from datagen.io.images import write_png
from datagen.io.outputs import VIEWS, read_manifest, read_roots, read_view
from datagen.io.overlay import render_image
from datagen.outdir import check_output_folder, mark_output, staged_folder
from datagen.viz import grid

SHEET_IMAGES = 12
SHEET_TILE = (320, 240)


def _plt():  # noqa: ANN202 - matplotlib.pyplot
    import matplotlib

    matplotlib.use("Agg")
    # category names are data, not mathtext: "$x^$" is drawn as typed, never parsed
    matplotlib.rcParams["text.parse_math"] = False
    import matplotlib.pyplot as plt

    return plt


def _save(fig, path: Path) -> str:  # noqa: ANN001 - a matplotlib Figure
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    _plt().close(fig)
    return path.name


def _bars(counts: dict[str, int], title: str, path: Path) -> str:
    plt = _plt()
    names = list(counts)
    fig, ax = plt.subplots(figsize=(7, max(2.0, 0.28 * len(names) + 1)))
    ax.barh(names[::-1], [counts[n] for n in names][::-1], color="C0")
    ax.set_xlabel("instances")
    ax.set_title(title)
    return _save(fig, path)


def _hists(panels: list[tuple[str, np.ndarray | dict, str]], path: Path) -> str:
    """One row of histograms: (title, values or a dataset.json histogram, x label)."""
    plt = _plt()
    fig, axes = plt.subplots(1, len(panels), figsize=(4.2 * len(panels), 3.2), squeeze=False)
    for ax, (title, data, xlabel) in zip(axes[0], panels, strict=True):
        if isinstance(data, dict):  # {bins, counts}: already binned
            edges = np.asarray(data["bins"], float)
            ax.bar(edges[:-1], data["counts"], width=np.diff(edges), align="edge",
                   color="C0", edgecolor="white")
        elif len(data):
            ax.hist(data, bins=20, color="C0", edgecolor="white")
        ax.set_title(title)
        ax.set_xlabel(xlabel)
        ax.set_ylabel("count")
    return _save(fig, path)


def _viewpoints(anns: list[dict]) -> dict[str, np.ndarray]:
    """The camera in each object's frame: azimuth about z and elevation above the x-y plane
    (degrees), distance (metres)."""
    az, el, dist = [], [], []
    for a in anns:
        T = a.get("T_cam_obj")
        if T is None:
            continue
        T = np.asarray(T, float)
        c = -T[:3, :3].T @ T[:3, 3]  # camera centre in the object frame
        r = float(np.linalg.norm(c))
        if r <= 0:
            continue
        az.append(np.degrees(np.arctan2(c[1], c[0])) % 360)
        el.append(np.degrees(np.arcsin(np.clip(c[2] / r, -1, 1))))
        dist.append(r)
    return {"azimuth": np.asarray(az), "elevation": np.asarray(el), "distance": np.asarray(dist)}


def _sheet_images(images: list[dict]) -> list[dict]:
    """The images of the contact sheet: all, or SHEET_IMAGES spread evenly."""
    if len(images) <= SHEET_IMAGES:
        return images
    return [images[int(k)] for k in np.linspace(0, len(images) - 1, SHEET_IMAGES).round()]


def _sheet(root: Path, images: list[dict], path: Path) -> str:
    tiles = []
    for iid in (im["id"] for im in _sheet_images(images)):
        pic = render_image(root, iid, "objects", legend=False)
        tile = cv2.resize(pic, SHEET_TILE, interpolation=cv2.INTER_AREA)
        cv2.putText(tile, f"image {iid}", (6, 16), cv2.FONT_HERSHEY_SIMPLEX, 0.45,
                    (255, 255, 255), 2, cv2.LINE_AA)
        cv2.putText(tile, f"image {iid}", (6, 16), cv2.FONT_HERSHEY_SIMPLEX, 0.45,
                    (0, 0, 0), 1, cv2.LINE_AA)
        tiles.append(tile)
    write_png(path, grid(tiles, 4)[..., ::-1])
    return path.name


def build_report(root: Path, target: Path, overwrite: bool = False) -> Path:
    """Write the card of output `root` into the folder `target` (new or empty; with
    `overwrite`, what it holds is replaced once the card is written); return index.html."""
    root = Path(root)
    manifest = read_manifest(root)
    if manifest is None:
        raise InputError("not a datagen output (no dataset.json)", root)
    roots = read_roots(root, manifest)  # the output, and the dataset its images link to
    check_output_folder(Path(target), inputs=roots, datasets=roots, replace=overwrite)
    stage = staged_folder(Path(target), replace=overwrite)  # before the COCO files are read
    coco = {v: read_view(root, v) for v in VIEWS if (root / "coco" / f"{v}.json").is_file()}
    if "objects" not in coco:
        raise InputError("no coco/objects.json in this output", root)
    # the images drawn, wherever their links lead, are inputs too
    sheet = [root / im["file_name"] for im in _sheet_images(coco["objects"]["images"])]
    check_output_folder(Path(target), inputs=sheet, replace=overwrite)
    with stage as tmp:
        mark_output(tmp, "report")
        _write(root, manifest, coco, tmp)
    return Path(target) / "index.html"


def _write(root: Path, manifest: dict, coco: dict[str, dict], out: Path) -> None:
    sections = []
    objs = coco["objects"]
    # render --preset pair: each view twice (PR and DR) with identical labels; the second
    # of each pair is left out of the counts and histograms, so nothing counts double
    twins = {im["id"] for im in objs["images"] if isinstance(im.get("pair_im_id"), int)
             and isinstance(im.get("im_id"), int) and im["pair_im_id"] < im["im_id"]}
    coco = {v: {**d, "annotations": [a for a in d["annotations"]
                                     if a.get("image_id") not in twins]}
            for v, d in coco.items()}
    objs = coco["objects"]
    n_images, n_anns = len(objs["images"]), len(objs["annotations"])
    for view, data in coco.items():
        names = {c["id"]: c["name"] for c in data["categories"]}
        counts = Counter(names.get(a["category_id"], str(a["category_id"]))
                         for a in data["annotations"])
        if counts:
            ordered = {names[k]: counts[names[k]] for k in sorted(names) if names[k] in counts}
            sections.append((f"Instances per {view[:-1]}",
                             _bars(ordered, f"{view}.json: visible instances",
                                   out / f"counts_{view}.png")))
    anns = objs["annotations"]
    vis = np.asarray([a["visib_fract"] for a in anns if isinstance(a.get("visib_fract"),
                                                                   (int, float))])
    size = np.sqrt(np.asarray([a["area"] for a in anns], float))
    panels: list[tuple[str, np.ndarray | dict, str]] = [
        ("instance size", size, "sqrt(mask area) [px]")]
    if len(vis):
        panels.insert(0, ("visibility", vis, "visib_fract"))
    sections.append(("Visibility and instance size", _hists(panels, out / "instances.png")))
    cam = (manifest.get("scenes") or {}).get("camera") if isinstance(
        manifest.get("scenes"), dict) else None
    if cam:
        sections.append(("Camera coverage (drawn by render)", _hists(
            [("yaw", cam["yaw_deg"], "degrees"), ("pitch", cam["pitch_deg"], "degrees"),
             ("distance", cam["distance_m"], "metres")], out / "cameras.png")))
    scenes = manifest.get("scenes")
    content: dict = scenes if isinstance(scenes, dict) else {}
    panels = [(title, content[key], unit) for title, key, unit in (
        ("object pixel share", "object_share", "share of the image"),
        ("clutter per scene", "clutter_per_scene", "unlabelled pieces"))
        if isinstance(content.get(key), dict) and content[key].get("n")]
    if panels:
        sections.append(("Scene content (drawn by render)", _hists(panels,
                                                                   out / "content.png")))
    vp = _viewpoints(anns)
    if len(vp["distance"]):
        sections.append(("Viewpoints in the object frames", _hists(
            [("azimuth", vp["azimuth"], "degrees"), ("elevation", vp["elevation"], "degrees"),
             ("distance", vp["distance"], "metres")], out / "viewpoints.png")))
    sections.append(("Contact sheet", _sheet(root, objs["images"], out / "contact_sheet.png")))
    head = {k: manifest[k] for k in ("command", "version", "format_version", "seed")
            if manifest.get(k) is not None}  # parts-from-poses and label-icp draw nothing
    rows = "".join(f"<tr><th>{html.escape(k)}</th><td><code>{html.escape(str(v))}</code></td>"
                   "</tr>" for k, v in head.items())
    pairs = (f" ({len(twins)} PR/DR pairs with identical labels: each pair counted once "
             "below)") if twins else ""
    rows += (f"<tr><th>images</th><td>{n_images}{pairs}</td></tr><tr><th>object instances"
             f"</th><td>{n_anns}</td></tr>")
    figs = "".join(f'<section><h2>{html.escape(t)}</h2><img src="{src}" alt="{html.escape(t)}">'
                   "</section>" for t, src in sections)
    name = html.escape(root.name)
    page = f"""<!doctype html>
<html lang="en"><head><meta charset="utf-8"><title>datagen dataset card: {name}</title>
<style>body{{font-family:sans-serif;margin:24px;max-width:1400px}}img{{max-width:100%;
border:1px solid #ddd}}th{{text-align:left;padding-right:16px}}pre{{background:#f6f6f6;
padding:12px;overflow:auto;max-height:480px}}</style></head><body>
<h1>Dataset card: {name}</h1>
<table>{rows}</table>
{figs}
<section><h2>Manifest (dataset.json)</h2><pre>{html.escape(json.dumps(manifest, indent=1,
                                                                     sort_keys=True))}</pre>
</section></body></html>
"""
    (out / "index.html").write_text(page, encoding="utf-8")
