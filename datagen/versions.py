"""The versions of the libraries that shape an output's bytes, as recorded in dataset.json.

The same command with the same seed gives the same bytes only on the same stack: numpy's
random streams and linear algebra, open3d's ray casting, pybullet's physics, OpenCV's image
codecs and filters, trimesh's mesh loading (and bpy's Cycles for `--renderer cycles`) all
leave their mark. A finished run re-run under other versions is still "complete", but the
CLI says that a new run would differ (`version_change`).
"""

from __future__ import annotations

#: distribution name -> the name shown to users
SHAPING = {"numpy": "numpy", "open3d": "open3d", "pybullet": "pybullet",
           "opencv-python-headless": "OpenCV", "trimesh": "trimesh"}
#: only recorded by runs that use it
OPTIONAL = {"bpy": "bpy"}
NAMES = {**SHAPING, **OPTIONAL}


def _version(dist: str) -> str | None:
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version(dist)
    except PackageNotFoundError:
        if dist == "opencv-python-headless":  # another OpenCV wheel (opencv-python, contrib)
            try:
                import cv2

                return str(cv2.__version__)
            except ImportError:
                return None
        return None


def library_versions(extra: tuple[str, ...] = ()) -> dict[str, str | None]:
    """{distribution: version or None when not installed} for the shaping libraries and
    `extra` ones (e.g. "bpy" for a Cycles run)."""
    return {d: _version(d) for d in (*SHAPING, *extra)}


def version_change(recorded: object) -> str | None:
    """What differs between the versions a run recorded (dataset.json "libraries") and the
    installed ones, as "numpy 1.26.4 -> 2.4.6, OpenCV 4.11.0 -> 5.1.0"; None when the same or
    when nothing usable was recorded (a run of an older datagen)."""
    if not isinstance(recorded, dict):
        return None
    changes = []
    for dist, was in sorted(recorded.items()):
        if dist not in NAMES or not (was is None or isinstance(was, str)):
            continue
        now = _version(dist)
        if now != was:
            changes.append(f"{NAMES[dist]} {was or 'absent'} -> {now or 'absent'}")
    return ", ".join(changes) or None
