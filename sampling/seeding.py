"""Seeding the planners' random streams without building a numpy Generator per call.

``np.random.default_rng(seed)`` costs about 13 us (its ``SeedSequence``
hashing), more than a whole easy planning query's fixed overhead allows
(issue 9: at most 50 us per ``sampling.plan`` call besides the solve).
Every planner draws its numbers inside its compiled loop from a
xoshiro256** state (:func:`sampling.tree.rng_state`), so :func:`sampling.plan`
hands the planner a :class:`SeededStream` instead: the seed, with the
xoshiro words derived from it directly by SplitMix64 (Steele, Lea & Flood
2014; the seeding Blackman & Vigna recommend for xoshiro).  The words are
computed by a small compiled kernel (:func:`_splitmix_fill`, well under
1 us; the pure-Python :func:`splitmix64_words`, the reference it is tested
against and the fallback for seeds >= 2**63, takes 8-25 us on a loaded
machine, most of a query's fixed cost on the easy scenes).  Code
that wants a real :class:`numpy.random.Generator` gets one, built lazily from
the same seed (attribute access is forwarded to it).
"""

from __future__ import annotations

import functools
from typing import Any

import numpy as np
from numba import njit

from trajopt.world import numba_boot

numba_boot.ensure()  # before any of this module's functions can compile

__all__ = ["WARMED", "SeededStream", "splitmix64_words", "warm"]

_M64 = (1 << 64) - 1
_I63 = 1 << 63


@njit(cache=True, _nrt=False)
def _splitmix_fill(state: int, out: np.ndarray) -> int:  # pragma: no cover - compiled
    """Fill ``out`` (uint64) with SplitMix64 outputs from ``state`` (< 2**63); new state.

    Returns the new state as a signed 64-bit integer (its bit pattern).
    """
    x = np.uint64(state)
    for i in range(out.shape[0]):
        x = x + np.uint64(0x9E3779B97F4A7C15)
        z = x
        z = (z ^ (z >> np.uint64(30))) * np.uint64(0xBF58476D1CE4E5B9)
        z = (z ^ (z >> np.uint64(27))) * np.uint64(0x94D049BB133111EB)
        out[i] = z ^ (z >> np.uint64(31))
    return np.int64(x)


#: ``[True]`` once :func:`warm` ran (the kernel is then used by :meth:`SeededStream.words`).
WARMED = [False]


def warm() -> None:
    """Compile (or load from numba's cache) the seeding kernel, once per process."""
    if not WARMED[0]:
        _splitmix_fill(0, np.empty(1, np.uint64))
        WARMED[0] = True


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
        """The next ``n`` words as a fresh uint64 array (SplitMix64, :func:`splitmix64_words`)."""
        if self._state < _I63 and WARMED[0]:
            out = np.empty(n, np.uint64)
            self._state = _splitmix_fill(self._state, out) & _M64
            return out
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
