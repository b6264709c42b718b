"""Load every COCO view of a datagen output with torchvision, rooted at the output folder.

    python tests/torchvision_check.py OUT

`CocoDetection(root=OUT, annFile=OUT/coco/<view>.json)` wrapped for the v2 transforms
(boxes, labels, masks): every image and every mask must load, one mask per box and label, of
the image's size. Prints one line per view; exits 1 on the first failure.
"""

from __future__ import annotations

import sys
from pathlib import Path

from torchvision.datasets import CocoDetection, wrap_dataset_for_transforms_v2


def main(out: Path) -> int:
    for ann in sorted((out / "coco").glob("*.json")):
        ds = wrap_dataset_for_transforms_v2(CocoDetection(root=str(out), annFile=str(ann)),
                                            target_keys=("boxes", "labels", "masks"))
        n = 0
        for img, t in ds:
            if not t:  # an image without annotations
                continue
            k = t["masks"].shape[0]
            if not (k == t["boxes"].shape[0] == t["labels"].shape[0] and
                    tuple(t["masks"].shape[1:]) == img.size[::-1]):
                sys.stderr.write(f"{ann.name}: masks, boxes and labels disagree\n")
                return 1
            n += k
        sys.stdout.write(f"{ann.name}: {len(ds)} images, {n} instances\n")
    return 0


if __name__ == "__main__":
    sys.exit(main(Path(sys.argv[1])))
