"""Random streams: one per item and purpose, so an optional stage changes no other draw.

Item i of a run with seed s owns `SeedSequence([s, i])`. Each purpose ("layout", "physics",
and per view "camera", "light", "background", "noise", ...) is a named child of it: the
child's spawn key is (crc32(name), *sub-indices), as `SeedSequence.spawn` builds children.
Drawing more or fewer numbers from one stream (depth noise switched on, three lights instead
of one, a physics retry) leaves every other stream as it was. The dataset depends neither on
the number of workers nor on the backend.
"""

from __future__ import annotations

import zlib
from dataclasses import dataclass, field

import numpy as np


def purpose_key(name: str) -> int:
    return zlib.crc32(name.encode("utf-8"))


@dataclass
class Streams:
    """The random streams of one item. `rng(purpose, *sub)` gives a fresh generator each
    call; the same purpose and sub-indices always give the same numbers."""

    seed: int
    index: int
    _root: np.random.SeedSequence = field(init=False, repr=False)

    def __post_init__(self) -> None:
        self._root = np.random.SeedSequence([self.seed, self.index])

    @property
    def entropy(self) -> list[int]:
        """What the manifest records: the item's SeedSequence entropy."""
        return [self.seed, self.index]

    def seed_sequence(self, purpose: str, *sub: int) -> np.random.SeedSequence:
        return np.random.SeedSequence(self._root.entropy,
                                      spawn_key=(purpose_key(purpose), *map(int, sub)))

    def rng(self, purpose: str, *sub: int) -> np.random.Generator:
        return np.random.default_rng(self.seed_sequence(purpose, *sub))
