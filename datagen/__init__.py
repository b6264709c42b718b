"""datagen: training data for robot perception (masks, affordances, object and part poses)."""

from importlib.metadata import PackageNotFoundError, version

try:
    __version__ = version("datagen")
except PackageNotFoundError:  # running from a source tree without installation
    __version__ = "0.0.0+src"

__all__ = ["__version__"]
