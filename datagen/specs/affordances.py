"""The affordance vocabulary (datagen/data/affordances.yaml) and mappings to other label sets."""

from __future__ import annotations

from functools import lru_cache
from pathlib import Path

import yaml

VOCAB_FILE = Path(__file__).resolve().parent.parent / "data" / "affordances.yaml"


@lru_cache(maxsize=1)
def _load() -> dict:
    with open(VOCAB_FILE) as f:
        return yaml.safe_load(f)


def affordance_names() -> dict[int, str]:
    """Our default vocabulary: id (1..9) -> name."""
    return {int(k): str(v) for k, v in _load()["default"].items()}


def affordance_ids() -> dict[str, int]:
    """Name -> id in our default vocabulary."""
    return {v: k for k, v in affordance_names().items()}


def label_sets() -> list[str]:
    return sorted(_load()["sets"])


def map_to_set(label_set: str) -> dict[int, int]:
    """Our affordance id -> the id in `label_set` (0 where that set has no such label)."""
    data = _load()
    if label_set not in data["sets"]:
        raise KeyError(f"unknown label set {label_set!r}; known: {', '.join(label_sets())}")
    target = {str(v): int(k) for k, v in data["sets"][label_set].items()}
    out = {}
    for our_id, name in affordance_names().items():
        other = data["mappings"][label_set].get(name)
        out[our_id] = target[other] if other is not None else 0
    return out
