"""The `datagen` command's entry point: the CLI imported here, so that a Ctrl-C during the
imports (typer, rich, numpy: the first ~0.2 s) is the one abort line and exit code 130, as
it is later, not a KeyboardInterrupt traceback."""

from __future__ import annotations

import sys


def main() -> None:
    try:
        from datagen.cli import run
    except KeyboardInterrupt:
        sys.stderr.write("aborted: nothing was written (a partial output is never left "
                         "behind)\n")
        sys.exit(130)
    run()
