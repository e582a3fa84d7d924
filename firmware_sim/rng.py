"""Every random source of a run comes from ONE seed: SeedSequence(seed).spawn, one per source.

Each source is a `RandomSource` that draws numbers in blocks (fast in a per-substep
loop) from its own numpy Generator. Sources are identified by name; their spawn
index is fixed by `SOURCE_NAMES`, so adding a source at the end never changes the
numbers any existing source produces for a given seed.
"""

from __future__ import annotations

import itertools
from collections.abc import Iterator

import numpy as np

SOURCE_NAMES: tuple[str, ...] = (
    "slip_left",
    "slip_right",
    "imu",
    "dock",
    "steer",
    "battery",
    "faults_tx",
    "faults_rx",
    "ahrs",
)
"""Spawn order of the named random sources (append only)."""

_BLOCK = 1024


class RandomSource:
    """Buffered standard-normal and uniform [0, 1) draws from one numpy Generator."""

    __slots__ = ("_gen", "_normal", "_ni", "_uniform", "_ui")

    def __init__(self, gen: np.random.Generator) -> None:
        self._gen = gen
        self._normal: list[float] = []
        self._ni = 0
        self._uniform: list[float] = []
        self._ui = 0

    def normal(self) -> float:
        """One standard normal draw (mean 0, std 1)."""
        if self._ni >= len(self._normal):
            self._normal = self._normal_block()
            self._ni = 0
        value = self._normal[self._ni]
        self._ni += 1
        return value

    def normals(self, n: int) -> list[float]:
        """The next n standard normal draws (the same numbers as n calls of normal())."""
        i = self._ni
        j = i + n
        if j <= len(self._normal):  # the usual case: a slice of the buffered block
            self._ni = j
            return self._normal[i:j]
        out: list[float] = []
        while len(out) < n:
            if self._ni >= len(self._normal):
                self._normal = self._normal_block()
                self._ni = 0
            take = min(n - len(out), len(self._normal) - self._ni)
            out.extend(self._normal[self._ni:self._ni + take])
            self._ni += take
        return out

    def normal_groups(self, n: int) -> Iterator[tuple[float, ...]]:
        """Endless n-tuples of the next standard normal draws (the numbers successive
        normals(n) calls would give); a C iterator: one next() per group, no Python call.

        It owns the source's normals from then on (draw them through it alone).
        """
        rest = self._normal[self._ni:]
        self._normal, self._ni = [], 0
        blocks = iter(self._normal_block, None)  # a list is never None: endless
        draws = itertools.chain(rest, itertools.chain.from_iterable(blocks))
        # n references to one iterator: each tuple is n consecutive draws
        return zip(*[draws] * n, strict=True)

    def _normal_block(self) -> list[float]:
        """The generator's next block of standard normal draws."""
        return self._gen.standard_normal(_BLOCK).tolist()

    def uniform(self) -> float:
        """One uniform draw in [0, 1)."""
        if self._ui >= len(self._uniform):
            self._uniform = self._gen.random(_BLOCK).tolist()
            self._ui = 0
        value = self._uniform[self._ui]
        self._ui += 1
        return value

    def uniforms(self, n: int) -> list[float]:
        """The next n uniform draws in [0, 1) (the same numbers as n calls of uniform())."""
        i = self._ui
        j = i + n
        if j <= len(self._uniform):  # the usual case: a slice of the buffered block
            self._ui = j
            return self._uniform[i:j]
        return [self.uniform() for _ in range(n)]  # across a block boundary (rare)

    def integers(self, low: int, high: int) -> int:
        """One integer uniform in [low, high) (unbuffered; for rare events)."""
        return int(self._gen.integers(low, high))


class RandomStreams:
    """All random sources of one run, derived from a single integer seed."""

    def __init__(self, seed: int) -> None:
        if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
            raise ValueError(f"seed = {seed!r}: expected an integer >= 0")
        self.seed = seed
        children = np.random.SeedSequence(seed).spawn(len(SOURCE_NAMES))
        self._sources = {
            name: RandomSource(np.random.Generator(np.random.PCG64(child)))
            for name, child in zip(SOURCE_NAMES, children, strict=True)
        }

    def get(self, name: str) -> RandomSource:
        """The random source called `name` (one of SOURCE_NAMES)."""
        try:
            return self._sources[name]
        except KeyError:
            raise KeyError(
                f"random source {name!r} unknown; expected one of {', '.join(SOURCE_NAMES)}"
            ) from None
