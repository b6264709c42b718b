"""Run one of bop_toolkit's scripts whose parameters are a top-level `p = {...}` dict
(calc_gt_info.py, enumerate_test_targets.py, eval_bop19_pose.py) with some of them set, as
a user edits the script: `p.update(OVERRIDES)` is inserted right after that dict; nothing
else of the script changes. Arguments after the overrides are passed to the script.

    BOP_PYTHON tests/bop_toolkit_run.py SCRIPT '{"dataset": "tools", ...}' [ARGS...]
"""

import json
import re
import sys

script, overrides = sys.argv[1], json.loads(sys.argv[2])
src = open(script, encoding="utf-8").read()
m = re.search(r"^p = \{.*?^\}\n", src, flags=re.S | re.M)
if m is None:
    raise SystemExit(f"{script}: no top-level `p = {{...}}` dict")
src = src[:m.end()] + f"p.update({overrides!r})\n" + src[m.end():]
sys.argv = [script, *sys.argv[3:]]
sys.path.insert(0, str(__import__("pathlib").Path(script).parent))
exec(compile(src, script, "exec"), {"__name__": "__main__", "__file__": script})  # noqa: S102
