#!/usr/bin/env bash
# Idempotent set-up on Debian/Ubuntu: system libraries the wheels need, a virtual environment
# and the package in it:
#   setup.sh          .venv         datagen as a user installs it
#   setup.sh dev      .venv         datagen with the test tools (the same numpy/OpenCV stack)
#   setup.sh cycles   .venv-cycles  datagen with the test tools and bpy (Blender pins numpy < 2,
#                                   so the Cycles tests run on a stack of their own)
# A second run with an unchanged pyproject.toml installs nothing.
set -euo pipefail
cd "$(dirname "$0")/.."
extra="${1:-}"
case "$extra" in
  ""|dev) venv=.venv ;;
  cycles) venv=.venv-cycles ;;
  *) echo "usage: setup.sh [dev|cycles]" >&2; exit 2 ;;
esac

as_root() { if [ "$(id -u)" = 0 ]; then "$@"; elif command -v sudo >/dev/null; then sudo "$@"; else
  echo "need root (or sudo) to install: $*" >&2; exit 1; fi; }

PY="${PYTHON:-}"
if [ -z "$PY" ]; then
  for cand in python3.11 python3; do command -v "$cand" >/dev/null && { PY="$cand"; break; }; done
fi
[ -n "$PY" ] || { echo "python3.11 not found" >&2; exit 1; }

missing=()
for pkg in libusb-1.0-0 libegl1 libgl1 libgomp1; do
  dpkg -s "$pkg" >/dev/null 2>&1 || missing+=("$pkg")
done
# bpy (the cycles extra) links the X11 client libraries even without a display
if [ "$extra" = cycles ]; then
  for pkg in libx11-6 libxext6 libxrender1 libxfixes3 libxi6 libxkbcommon0 libsm6 libice6; do
    dpkg -s "$pkg" >/dev/null 2>&1 || missing+=("$pkg")
  done
fi
if ! "$PY" -c "import ensurepip, venv" >/dev/null 2>&1; then
  missing+=("python3-venv")
fi
# the test suite loads `datagen report`'s page in headless Chromium (Debian's package; where
# it cannot be installed, e.g. Ubuntu's snap-only chromium, that one test skips)
want_chromium=no
if [ "$extra" = dev ] && ! command -v chromium >/dev/null && ! command -v chromium-browser >/dev/null &&
   command -v apt-get >/dev/null; then
  want_chromium=yes
fi
if [ ${#missing[@]} -gt 0 ] && command -v apt-get >/dev/null; then
  echo "installing system packages: ${missing[*]}"
  as_root apt-get update -qq
  as_root env DEBIAN_FRONTEND=noninteractive apt-get install -y -qq "${missing[@]}" >/dev/null
fi
if [ "$want_chromium" = yes ]; then
  echo "installing system package: chromium (for the report test)"
  { [ ${#missing[@]} -gt 0 ] || as_root apt-get update -qq; } &&
    as_root env DEBIAN_FRONTEND=noninteractive apt-get install -y -qq chromium >/dev/null ||
    echo "chromium could not be installed: the report page test will skip" >&2
fi

# what is installed, and from which pyproject.toml: unchanged -> nothing to do
stamp="$venv/.datagen-setup"
want="$(cat pyproject.toml | sha256sum | cut -c1-16) extra=${extra:-none} $("$PY" -V 2>&1)"
if [ -x "$venv/bin/python" ] && [ -f "$stamp" ] && [ "$(cat "$stamp")" = "$want" ] &&
   "$venv/bin/python" -c "import datagen" >/dev/null 2>&1; then
  exit 0
fi
[ -x "$venv/bin/python" ] || "$PY" -m venv "$venv"
case "$extra" in
  "") spec="." ;;
  dev) spec=".[dev]" ;;
  cycles) spec=".[dev,cycles]" ;;
esac
# pip's own chatter (setuptools' editable-install banner, index warnings) goes to a log that
# is shown only when the install fails.
# --no-compile: pip would byte-compile every installed module (ray, bpy, open3d, scipy:
# ~20 s of a fresh install here); Python compiles the few a run imports, once, on use
log=$(mktemp)
if ! { "$venv/bin/python" -m pip install -q --upgrade pip &&
       "$venv/bin/python" -m pip install -q --no-compile -e "$spec"; } >"$log" 2>&1; then
  cat "$log" >&2; rm -f "$log"
  echo "setup.sh: installing datagen$([ -n "$extra" ] && echo "[$extra]") into $venv failed (pip's output above)" >&2
  exit 1
fi
rm -f "$log"
echo "$want" > "$stamp"
