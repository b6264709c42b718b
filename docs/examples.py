"""Run the worked examples whose printed lines the docs quote, and rewrite their blocks in
docs/*.md with what the commands print now.

    .venv/bin/python docs/examples.py                  # all of them, about 4 minutes on 2 cores
    .venv/bin/python docs/examples.py refer eval-poses # some, by name (--list names them)
    .venv/bin/python docs/examples.py --check          # compare only; exit 1 where a block differs

A generated block in the markdown lies between two markers,

    <!-- example: NAME sha=DIGEST -->
    ...the commands and the lines they printed...
    <!-- /example -->

and only the text between them is replaced. DIGEST is the first 12 hex digits of the
SHA-256 of that text: tests/test_docs.py tells a block this script wrote from one edited by
hand with it (the markers may also sit inside a line, around a few words of prose).

Each example is a list of steps: a command as the doc shows it (bash), what of its output
goes into the doc (lines after it, or a comment at the end of its line), and whether it is
run at all (a heavier variant the doc only mentions is shown, not run). The commands run
in a scratch folder laid out as a checkout (`main/` with `part_specs`, `meshes`, `bench` and
`tests` linked to this repository's, `shared` beside it linked to ../shared), one per
example, so `outputs/...` is always a fresh folder and the paths printed are the doc's.
Examples that need ../shared/data are skipped with a message where it is absent.
"""

from __future__ import annotations

import hashlib
import os
import re
import shutil
import subprocess
import sys
import tempfile
import textwrap
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
SHARED = REPO.parent / "shared"
#: the folders a command names by a path relative to the repository root
LINKED = ("part_specs", "meshes", "bench", "tests")
MARKER = re.compile(r"<!-- example: (?P<name>[\w-]+) sha=(?P<sha>[0-9a-f]{12}) -->"
                    r"(?P<body>.*?)<!-- /example -->", re.S)


@dataclass(frozen=True)
class Step:
    """One command of an example. `note` turns its output into the comment lines shown
    after it, `comment` (text, or a function of the output) ends its last line at column
    `col`."""

    command: str
    note: Callable[[str], list[str]] | None = None
    comment: str | Callable[[str], str] = ""
    col: int = 0
    run: bool = True  # False: shown only
    shown: bool = True  # False: run only (makes what a later step reads)


@dataclass(frozen=True)
class Example:
    """A fenced block of `doc` made of `steps` (after the fixed lines `head`), then the
    markdown `after` makes of the outputs; `extra` are further blocks (name, doc, text of
    the outputs) that quote the same run elsewhere."""

    name: str
    doc: str
    steps: tuple[Step, ...]
    cheap: bool = False  # seconds and shipped data only: tests/test_docs.py runs it again
    shared: bool = False  # needs ../shared/data
    head: tuple[str, ...] = ()
    indent: str = ""  # the block lies in a list item
    after: Callable[[list[str]], str] | None = None
    extra: tuple[tuple[str, str, Callable[[list[str]], str]], ...] = ()


def digest(body: str) -> str:
    return hashlib.sha256(body.encode()).hexdigest()[:12]


# --- what of an output goes into the doc -------------------------------------------------

def first(pattern: str, out: str) -> str:
    """The first line of `out` that matches `pattern` (a regex), stripped."""
    for line in out.splitlines():
        if re.search(pattern, line):
            return line.strip()
    raise SystemExit(f"no line matching {pattern!r} in:\n{out[-2000:]}")


def checks(out: str) -> str:
    """`validate`'s count, as `"... all N checks passed"`."""
    n = re.search(r": all (\d+) checks passed", first("checks passed", out)).group(1)
    return f'"... all {n} checks passed"'


def wrapped(pattern: str) -> Callable[[str], list[str]]:
    """The first line matching `pattern` as comment lines of at most 100 characters, never
    broken between a word and its number ("location 25")."""
    def note(out: str) -> list[str]:
        line = re.sub(r" (?=\d)", "\0", first(pattern, out))
        return [w.replace("\0", " ") for w in textwrap.wrap(
            line, 100, initial_indent="# ", subsequent_indent="#   ", break_on_hyphens=False)]
    return note


def table(out: str, which: int = 0) -> list[str]:
    """The `which`-th markdown table `out` prints (its lines, header included)."""
    tables, rows = [], []
    for line in out.splitlines() + [""]:
        if line.startswith("|"):
            rows.append(line)
        elif rows:
            tables.append(rows)
            rows = []
    return tables[which]


def column_range(rows: list[str], field: str) -> tuple[float, float]:
    """Least and greatest value of `field` over the object rows of `table` (no mean row)."""
    head = [c.strip() for c in rows[0].strip("|").split("|")]
    k = head.index(field)
    vals = [float(r.strip("|").split("|")[k]) for r in rows[2:] if "**mean**" not in r]
    return min(vals), max(vals)


def icp_quality(out: str) -> list[str]:
    """label-icp's quality table and its closing 'wrote' line, as comments."""
    lines = out.splitlines()
    start = next(i for i, x in enumerate(lines) if x.startswith("label-icp: pose quality"))
    end = next(i for i, x in enumerate(lines) if x.startswith("wrote "))
    return ["# " + x.rstrip() for x in lines[start:end + 1] if not x.startswith("INFO")]


def adds_summary(out: str) -> list[str]:
    rows = table(out)
    lo, hi = column_range(rows, "ADD-S mm")
    alo, ahi = column_range(rows, "ADD-S AUC")
    n = {r.strip("|").split("|")[1].strip() for r in rows[2:] if "**mean**" not in r}
    frames = f"all {n.pop()} frames" if len(n) == 1 else "its frames"
    return [f"# ADD-S {lo:.1f}-{hi:.1f} mm per object over {frames} "
            f"(ADD-S AUC {alo:.1f}-{ahi:.1f})"]


# --- the examples -------------------------------------------------------------------------

EVAL_PRED = '''python - <<'PY'
import json, numpy as np
from scipy.spatial.transform import Rotation
coco = json.load(open("outputs/eval-demo/coco/objects.json"))
preds = []
for a in coco["annotations"]:
    T = np.array(a["T_cam_obj"])
    T[:3, 3] += [0.01, 0.0, 0.0]                      # 1 cm along the camera's x
    if a["id"] % 2:                                   # every other one also turned 5 degrees
        T[:3, :3] = T[:3, :3] @ Rotation.from_euler("z", 5, degrees=True).as_matrix()
    preds.append({"image_id": a["image_id"], "object": a["category_id"], "T_cam": T.tolist()})
json.dump(preds, open("outputs/eval-demo-pred.json", "w"))
PY'''

REAL_OBJECTS = "002_master_chef_can,003_cracker_box,004_sugar_box,006_mustard_bottle"


def _real_eval(outs: list[str]) -> str:
    rows = table(outs[2])
    lo, hi = column_range(rows, "ADD-S mm")
    alo, ahi = column_range(rows, "ADD-S AUC")
    return f"ADD-S {lo:.1f}–{hi:.1f} mm, ADD-S AUC {alo:.1f}–{ahi:.1f} per object"


EXAMPLES = (
    Example("render", "docs/usage.md", cheap=True, steps=(
        Step("datagen render", comment="outputs/render, then:", col=51),
        Step("datagen validate outputs/render", comment=checks, col=51),
        Step("datagen render --preset dr --scenes 100 --views 10 --resolution 1280x720 "
             "--camera-model zed \\\n    --depth-noise stereo --formats coco,bop,usd --workers 2 "
             "--out outputs/dr720", run=False),
    )),
    Example("parts-from-poses", "docs/usage.md", cheap=True, steps=(
        Step("datagen sample-dataset outputs/sample-ycbv",
             comment="2 videos x 3 frames, YCB-Video layout", col=57),
        Step("datagen parts-from-poses outputs/sample-ycbv --out outputs/sample-ycbv-parts"),
        Step("datagen validate outputs/sample-ycbv-parts", comment=checks, col=57),
    )),
    Example("eval-poses", "docs/eval.md", cheap=True, steps=(
        Step("datagen render --scenes 2 --views 2 --out outputs/eval-demo"),
        Step(EVAL_PRED),
        Step("datagen eval poses outputs/eval-demo outputs/eval-demo-pred.json --parts \\\n"
             "    --out outputs/eval-demo-report.json"),
    ), after=lambda outs: "\nprints (this machine, the default render seed):\n\n```\n"
                          + "\n".join(table(outs[2])) + "\n```\n"),
    Example("refer", "docs/usage.md", head=(
        "datagen refer OUT [--templates FILE.yaml] [--kinds class,attribute,location,relation,"
        "part]",
        "                  [--per-object 3] [--min-visible 0.3] [--xyz] [--xyz-png] [--seed 0]",
        "                  [--formats refcoco,ocid]"), steps=(
        Step("datagen render --preset dr --scenes 4 --views 2 --out outputs/render-refer "
             "--refer", note=wrapped(r"^wrote .*/refer: ")),
        Step("datagen validate outputs/render-refer"),
    )),
    Example("validate", "docs/usage.md", steps=(
        Step("datagen demo --out outputs/demo --images 12 --workers 2", shown=False),
        Step("datagen validate outputs/demo",
             comment=lambda out: f'"{first("checks passed", out)}", exit 0', col=34),
    )),
    Example("transmixup", "docs/usage.md", shared=True, steps=(
        Step("datagen transmixup ../shared/data/cleargrasp_coco/annotations.json --shots 3 "
             "--num-images 200"),
        Step("datagen validate outputs/transmixup", comment=checks, col=58),
    )),
    Example("transmixup-shipped", "docs/usage.md", steps=(
        Step("datagen render", comment="outputs/render, as in the README", col=58),
        Step("datagen transmixup outputs/render/coco/objects.json --shots 3 --num-images 20 "
             "\\\n    --out outputs/transmixup-render"),
        Step("datagen validate outputs/transmixup-render", comment=checks, col=58),
    )),
    Example("label-icp", "docs/usage.md", steps=(
        Step("datagen sample-dataset outputs/sample-capture --layout capture",
             comment="60 frames 640x480, truth.json", col=65),
        Step("datagen label-icp outputs/sample-capture --objects mallet,spatula,screwdriver "
             "--global \\\n    --out outputs/capture-icp", note=icp_quality),
        Step("datagen eval poses outputs/sample-capture outputs/capture-icp",
             comment="against truth.json:", col=65, note=adds_summary),
        Step("datagen parts-from-poses outputs/capture-icp --out outputs/capture-parts"),
        Step("datagen validate outputs/capture-parts", comment=checks, col=66),
        Step("# from guesses instead of a global search, the trajectory estimated instead of "
             "read:\ndatagen label-icp outputs/sample-capture --objects mallet,spatula,"
             "screwdriver \\\n    --init outputs/sample-capture/init_guess.yaml "
             "--ignore-trajectory --out outputs/capture-icp-init", run=False),
    )),
    Example("label-icp-real", "docs/usage.md", shared=True, indent="  ", steps=(
        Step("python bench/label_icp_real.py --write-init 0001 outputs/0001-init.yaml",
             comment="the GT 2 cm / 10° off"),
        Step("datagen label-icp ../shared/data/ycbv_real/data/0001 --init outputs/0001-init.yaml"
             f" \\\n    --objects {REAL_OBJECTS}", note=icp_quality),
        Step("datagen eval poses ../shared/data/ycbv_real outputs/0001-icp", note=adds_summary),
    ), extra=(("label-icp-real-eval", "docs/eval.md", _real_eval),)),
)


# --- running and rewriting ----------------------------------------------------------------

def scratch(root: Path) -> Path:
    """A folder laid out as a checkout beside ../shared, for the docs' relative paths."""
    main = root / "main"
    main.mkdir(parents=True)
    for name in LINKED:
        (main / name).symlink_to(REPO / name)
    if SHARED.is_dir():
        (root / "shared").symlink_to(SHARED)
    return main


def run_example(ex: Example, root: Path) -> dict[str, str]:
    """Run `ex` in a fresh scratch folder under `root`; its blocks' text by block name."""
    cwd = scratch(root / ex.name)
    env = dict(os.environ, PATH=f"{REPO / '.venv' / 'bin'}{os.pathsep}{os.environ['PATH']}",
               COLUMNS="200", NO_COLOR="1", TERM="dumb")
    lines, outs = list(ex.head), []
    for step in ex.steps:
        out = ""
        if step.run:
            done = subprocess.run(["bash", "-c", step.command], cwd=cwd, env=env, text=True,
                                  stdout=subprocess.PIPE, stderr=subprocess.STDOUT)
            out = done.stdout
            if done.returncode:
                raise SystemExit(f"{ex.name}: `{step.command}` exited {done.returncode}:\n"
                                 f"{out[-3000:]}")
        outs.append(out)
        if not step.shown:
            continue
        shown = step.command.split("\n")
        comment = step.comment(out) if callable(step.comment) else step.comment
        if comment:  # its "#" at column `col`, or two spaces after a longer command
            shown[-1] = shown[-1].ljust(max(step.col, len(shown[-1]) + 2)) + "# " + comment
        lines += shown + (step.note(out) if step.note else [])
    fence = ["```bash", *lines, "```"]
    body = "".join(f"\n{ex.indent}{line}" if line else "\n" for line in fence)
    body += f"\n{ex.indent}" + (ex.after(outs) if ex.after else "")
    return {ex.name: body} | {name: make(outs) for name, _, make in ex.extra}


def blocks(text: str) -> dict[str, re.Match[str]]:
    return {m["name"]: m for m in MARKER.finditer(text)}


def rewrite(doc: Path, new: dict[str, str]) -> list[str]:
    """Replace the bodies of `doc`'s blocks named in `new`; the names that changed."""
    text = doc.read_text()
    found = blocks(text)
    missing = set(new) - set(found)
    if missing:
        raise SystemExit(f"{doc}: no marker <!-- example: {sorted(missing)[0]} sha=... -->")
    changed = [n for n, body in new.items()
               if found[n]["body"] != body or found[n]["sha"] != digest(body)]
    for name in sorted(changed, key=lambda n: -found[n].start()):  # from the end: offsets hold
        m = found[name]
        text = (text[:m.start()] + f"<!-- example: {name} sha={digest(new[name])} -->"
                + new[name] + "<!-- /example -->" + text[m.end():])
    if changed:
        doc.write_text(text)
    return changed


def block_docs(ex: Example) -> dict[str, str]:
    """Each block of `ex` and the doc (relative path) it lies in."""
    return {ex.name: ex.doc} | {name: doc for name, doc, _ in ex.extra}


def say(line: str) -> None:
    sys.stdout.write(line + "\n")
    sys.stdout.flush()


def main(argv: list[str]) -> int:
    check = "--check" in argv
    names = [a for a in argv if not a.startswith("--")]
    if "--list" in argv:
        for ex in EXAMPLES:
            tags = ", ".join(t for t, on in (("cheap", ex.cheap), ("needs ../shared", ex.shared))
                             if on)
            say(f"{ex.name:18s} {ex.doc}{f' ({tags})' if tags else ''}")
        return 0
    unknown = set(names) - {ex.name for ex in EXAMPLES}
    if unknown:
        raise SystemExit(f"no example {sorted(unknown)[0]!r} (--list names them)")
    drift = []
    with tempfile.TemporaryDirectory(prefix="datagen-examples-") as tmp:
        for ex in EXAMPLES:
            if names and ex.name not in names:
                continue
            if ex.shared and not (SHARED / "data").is_dir():
                say(f"{ex.name}: skipped, needs {SHARED / 'data'}")
                continue
            say(f"{ex.name}: running")
            new = run_example(ex, Path(tmp))
            shutil.rmtree(Path(tmp) / ex.name, ignore_errors=True)
            for name, doc in block_docs(ex).items():
                path = REPO / doc
                if check:
                    m = blocks(path.read_text()).get(name)
                    if m is None or m["body"] != new[name]:
                        drift.append(f"{doc}: block {name!r}")
                elif rewrite(path, {name: new[name]}):
                    say(f"  rewrote {doc}: {name}")
    for d in drift:
        say(f"differs from what the commands print now: {d}")
    return 1 if drift else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
