"""Seeding the planners' random streams without building a numpy Generator per call.

``np.random.default_rng(seed)`` costs about 13 us (its ``SeedSequence``
hashing), more than a whole easy planning query's fixed overhead allows
(issue 9: at most 50 us per ``sampling.plan`` call besides the solve).
Every planner draws its numbers inside its compiled loop from a
xoshiro256** state (:func:`sampling.tree.rng_state`), so :func:`sampling.plan`
hands the planner a :class:`SeededStream` instead: the seed, with the
xoshiro words derived from it directly by SplitMix64 (Steele, Lea & Flood
2014; the seeding Blackman & Vigna recommend for xoshiro), about 2 us.  Code
that wants a real :class:`numpy.random.Generator` gets one, built lazily from
the same seed (attribute access is forwarded to it).
"""

from __future__ import annotations

import functools
from typing import Any

import numpy as np

__all__ = ["SeededStream", "splitmix64_words"]

_M64 = (1 << 64) - 1


@functools.lru_cache(maxsize=4096)
def splitmix64_words(state: int, n: int) -> tuple[tuple[int, ...], int]:
    """``n`` outputs of SplitMix64 from ``state``; returns ``(words, new_state)``.

    ``x += 0x9E3779B97F4A7C15; z = x; z = (z ^ z >> 30) * 0xBF58476D1CE4E5B9;
    z = (z ^ z >> 27) * 0x94D049BB133111EB; z ^= z >> 31`` (mod 2^64).
    """
    out = []
    x = state & _M64
    for _ in range(n):
        x = (x + 0x9E3779B97F4A7C15) & _M64
        z = x
        z = ((z ^ (z >> 30)) * 0xBF58476D1CE4E5B9) & _M64
        z = ((z ^ (z >> 27)) * 0x94D049BB133111EB) & _M64
        out.append(z ^ (z >> 31))
    return tuple(out), x


class SeededStream:
    """A planner's random source named by an integer seed (>= 0).

    :meth:`words` gives successive uint64 words (SplitMix64 of the seed);
    any other attribute is that of ``numpy.random.default_rng(seed)``,
    created on first use.  The same seed gives the same words.
    """

    __slots__ = ("_gen", "_state", "seed")

    def __init__(self, seed: int) -> None:
        self.seed = int(seed)
        self._state = self.seed
        self._gen: np.random.Generator | None = None

    def words(self, n: int) -> np.ndarray:
        """The next ``n`` words as a fresh uint64 array."""
        w, self._state = splitmix64_words(self._state, n)
        return np.array(w, dtype=np.uint64)

    @property
    def generator(self) -> np.random.Generator:
        """``numpy.random.default_rng(seed)`` (built once)."""
        if self._gen is None:
            self._gen = np.random.default_rng(self.seed)
        return self._gen

    def __getattr__(self, name: str) -> Any:
        return getattr(self.generator, name)
