"""Parse every COCO view of a datagen output with FiftyOne's COCO parser (its database is
not needed):

    python tests/fiftyone_check.py OUT

The parser is `fiftyone.utils.coco.load_coco_detection_annotations(extra_attrs=True)`, and
each annotation goes through `to_detection(load_segmentation=True)`, as FiftyOne's
COCODetectionDataset importer does. A reserved key raises there. Prints one line per view.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import fiftyone.utils.coco as fouc


def count_detections(ann: Path) -> int:
    """Parse one COCO file as FiftyOne's importer does; the number of detections. A
    reserved key raises in the parser; an annotation without a mask raises ValueError."""
    _, _, _, images, anns = fouc.load_coco_detection_annotations(str(ann), extra_attrs=True)
    classes = {c["id"]: c["name"] for c in json.loads(Path(ann).read_text())["categories"]}
    n = 0
    for image_id, objs in anns.items():
        size = (images[image_id]["width"], images[image_id]["height"])
        for o in objs:
            d = o.to_detection(size, classes_map=classes, load_segmentation=True,
                               include_id=True)
            if d is None or d.mask is None or not d.mask.any():
                raise ValueError(f"{Path(ann).name}: annotation {o.id} has no mask")
            n += 1
    return n


def main(out: Path) -> int:
    for ann in sorted((out / "coco").glob("*.json")):
        try:
            n = count_detections(ann)
        except ValueError as e:
            sys.stderr.write(f"{e}\n")
            return 1
        sys.stdout.write(f"{ann.name}: {n} detections\n")
    return 0


if __name__ == "__main__":
    sys.exit(main(Path(sys.argv[1])))
