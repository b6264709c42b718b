"""The worked examples in the docs against docs/examples.py, which runs them and writes
their blocks (`<!-- example: NAME sha=DIGEST -->` ... `<!-- /example -->`).

What is checked, and what is not:

- the cheap examples (seconds each, shipped data only: the default `render` and its
  validate count, the parts-from-poses sample, eval.md's worked example) are run again here
  and their blocks must be, text for text, what the commands print now;
- every block, cheap or heavy, must carry the digest of its own text (a block edited by
  hand, or merged, shows) and show the commands the script runs now;
- each example has its block in its doc and each block names an example.

The heavy examples (refer, demo's validate count, label-icp on the 60-frame capture and on
the real clip, transmixup) are not run here: their numbers may drift from what the code
prints until someone runs `python docs/examples.py` (or `--check`).
"""

from __future__ import annotations

import difflib
import importlib.util
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
SHARED = REPO.parent / "shared" / "data"

_spec = importlib.util.spec_from_file_location("docs_examples", REPO / "docs" / "examples.py")
examples = importlib.util.module_from_spec(_spec)
sys.modules["docs_examples"] = examples  # dataclasses look their module up
_spec.loader.exec_module(examples)

FIX = "run `.venv/bin/python docs/examples.py {}` and commit the docs it rewrites"


def _blocks() -> dict[str, tuple[str, object]]:
    """Every marked block of the docs: name -> (doc, match)."""
    found = {}
    for doc in sorted((REPO / "docs").glob("*.md")) + [REPO / "README.md"]:
        for name, m in examples.blocks(doc.read_text()).items():
            assert name not in found, f"block {name!r} in {found[name][0]} and {doc.name}"
            found[name] = (doc.relative_to(REPO).as_posix(), m)
    return found


def test_every_example_has_its_block_and_every_block_an_example():
    found = _blocks()
    expected = {name: doc for ex in examples.EXAMPLES
                for name, doc in examples.block_docs(ex).items()}
    assert {n: d for n, (d, _) in found.items()} == expected


@pytest.mark.parametrize("name", sorted(_blocks()))
def test_block_is_as_the_script_wrote_it(name):
    doc, m = _blocks()[name]
    ex = next((e for e in examples.EXAMPLES if name in examples.block_docs(e)), None)
    assert ex is not None, f"{doc}: block {name!r} names no example of docs/examples.py"
    assert m["sha"] == examples.digest(m["body"]), \
        f"{doc}: block {name!r} was edited after docs/examples.py wrote it; " + FIX.format(ex.name)
    if name != ex.name:  # a few words quoted elsewhere from the same run
        return
    shown = [line.strip() for line in m["body"].splitlines()]
    for step in ex.steps:
        if not step.shown:
            continue
        for line in step.command.splitlines():
            assert any(s.startswith(line.strip()) for s in shown), \
                f"{doc}: block {name!r} does not show `{line}`; " + FIX.format(ex.name)


@pytest.mark.parametrize("ex", [e for e in examples.EXAMPLES if e.cheap], ids=lambda e: e.name)
def test_cheap_example_prints_what_the_doc_says(ex, tmp_path):
    if ex.shared and not SHARED.is_dir():
        pytest.skip(f"needs {SHARED}")
    new = examples.run_example(ex, tmp_path)
    for name, doc in examples.block_docs(ex).items():
        m = examples.blocks((REPO / doc).read_text())[name]
        if m["body"] != new[name]:
            diff = "\n".join(difflib.unified_diff(m["body"].splitlines(), new[name].splitlines(),
                                                  f"{doc} (now)", "what it prints", lineterm=""))
            pytest.fail(f"{doc}: block {name!r} differs from what its commands print now; "
                        f"{FIX.format(ex.name)}\n{diff}")
