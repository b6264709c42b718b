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


def main(out: Path) -> int:
    for ann in sorted((out / "coco").glob("*.json")):
        _, _, _, images, anns = fouc.load_coco_detection_annotations(str(ann),
                                                                    extra_attrs=True)
        classes = {c["id"]: c["name"] for c in json.loads(ann.read_text())["categories"]}
        n = 0
        for image_id, objs in anns.items():
            size = (images[image_id]["width"], images[image_id]["height"])
            for o in objs:
                d = o.to_detection(size, classes_map=classes, load_segmentation=True,
                                   include_id=True)
                if d is None or d.mask is None or not d.mask.any():
                    sys.stderr.write(f"{ann.name}: annotation {o.id} has no mask\n")
                    return 1
                n += 1
        sys.stdout.write(f"{ann.name}: {n} detections\n")
    return 0


if __name__ == "__main__":
    sys.exit(main(Path(sys.argv[1])))
