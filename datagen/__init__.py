"""datagen: training data for robot perception (masks, affordances, object and part poses)."""

from __future__ import annotations

__all__ = ["__version__"]


def __getattr__(name: str) -> str:
    """`datagen.__version__`, read from the installed package's metadata on first use
    (importlib.metadata costs ~25 ms of start-up that most commands never need)."""
    if name != "__version__":
        raise AttributeError(f"module 'datagen' has no attribute {name!r}")
    from importlib.metadata import PackageNotFoundError, version

    try:
        v = version("datagen")
    except PackageNotFoundError:  # running from a source tree without installation
        v = "0.0.0+src"
    globals()["__version__"] = v
    return v
