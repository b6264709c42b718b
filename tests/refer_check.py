"""Run the real refer.py (lichengunc/refer, e3bbaa3: Python 2) on datagen refer outputs,
under a Python that has refer.py on its path and its dependencies (numpy, matplotlib,
scikit-image, pycocotools). The Python 3 fixes refer.py needs are applied here, to a copy:
print statements, cPickle, the pickle opened in text mode, and its bundled `external.mask`
(the same C code as pycocotools' mask). Nothing else of it is changed.

    REFER_PYTHON tests/refer_check.py DATA_ROOT [DATA_ROOT ...]

For every data_root: REFER(data_root, "refcoco", "unc"), then getMask for every ref; prints
one JSON line {refs, masks_equal_area, empty} over all roots."""

from __future__ import annotations

import importlib.util
import json
import re
import sys
import types


def load_refer() -> types.ModuleType:
    spec = importlib.util.find_spec("refer")
    if spec is None or spec.origin is None:
        raise SystemExit("refer.py is not on this Python's path")
    src = open(spec.origin, encoding="utf-8").read()
    src = src.replace("import cPickle as pickle", "import pickle")
    src = src.replace("from external import mask", "from pycocotools import mask")
    src = src.replace("pickle.load(open(ref_file, 'r'))", "pickle.load(open(ref_file, 'rb'))")
    src = re.sub(r"^(\s*)print (.*)$", r"\1print(\2)", src, flags=re.M)
    mod = types.ModuleType("refer")
    mod.__file__ = spec.origin
    exec(compile(src, spec.origin, "exec"), mod.__dict__)  # noqa: S102 - refer.py itself
    return mod


def main() -> None:
    refer = load_refer()
    n = equal = empty = 0
    for root in sys.argv[1:]:
        r = refer.REFER(root, dataset="refcoco", splitBy="unc")
        for ref in r.Refs.values():
            got = r.getMask(ref)
            m = got["mask"]
            ann = r.refToAnn[ref["ref_id"]]
            img = r.Imgs[ref["image_id"]]
            assert m.shape == (img["height"], img["width"]), (m.shape, img)
            n += 1
            equal += int(m.sum()) == int(ann["area"]) == int(got["area"])
            empty += not m.any()
            assert isinstance(r.getRefBox(ref["ref_id"]), list)
        for split in ("train", "val", "testA", "testB"):
            r.getRefIds(split=split)
    sys.stdout.write(json.dumps({"refs": n, "masks_equal_area": equal, "empty": empty}) + "\n")


if __name__ == "__main__":
    main()
