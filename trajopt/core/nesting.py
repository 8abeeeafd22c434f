"""A stated limit on how deeply the documents trajopt reads may nest.

Scene files and result files are trees of lists and mappings a few levels
deep: a polyhedron vertex coordinate is at depth 6
(``document > obstacles > item > polyhedron > vertices > vertex``), a result
file's deepest values are at depth 5.  Python's JSON and YAML readers recurse
once (or twice) per level, so a file with a few hundred levels of brackets ends
in a :class:`RecursionError` with thousands of lines of traceback instead of a
one-line error.  Every reader therefore refuses a document nested more than
:data:`MAX_NESTING_DEPTH` levels, *before* it recurses:

- JSON text: :func:`json_depth_violation` scans the text once (vectorised:
  the brackets outside strings, then a cumulative sum) and gives the line
  and column where the limit is first passed;
- YAML: the scene loader counts the depth while it composes the document
  (:mod:`trajopt.world.scene`), and checks the depth of the constructed
  values when aliases may have nested them further (:func:`value_depth`).

The depth of a scalar is 0; a list or mapping is one more than its deepest
item (``[]`` has depth 1, ``[[1]]`` depth 2).
"""

from __future__ import annotations

import re
from collections.abc import Mapping
from typing import Any

import numpy as np

__all__ = ["MAX_NESTING_DEPTH", "depth_rule", "json_depth_violation", "value_depth"]

#: Deepest nesting of lists and mappings a scene or result file may have (levels).
#: Ten times what the formats need, far below what Python's readers survive.
MAX_NESTING_DEPTH = 64

#: Bytes other than a quote and the four brackets (deleted before the vectorised scan).
_NOT_STRUCTURE = bytes(sorted(set(range(256)) - set(b'"[]{}')))
_STEP = np.zeros(256, dtype=np.int8)
_STEP[list(b"[{")] = 1
_STEP[list(b"]}")] = -1
#: A JSON string literal or a bracket (the slow scan that locates a violation).
_TOKEN = re.compile(r'"[^"\\]*(?:\\.[^"\\]*)*"|[\[\]{}]', re.DOTALL)


def depth_rule(where: str = "", limit: int = MAX_NESTING_DEPTH) -> str:
    """The rule as error messages state it; ``where`` (e.g. ``" at line 3"``) follows "deeply"."""
    return f"nested too deeply{where} (at most {limit} levels of lists and mappings)"


def json_depth_violation(text: str, limit: int = MAX_NESTING_DEPTH) -> tuple[int, int] | None:
    """Where JSON ``text`` first nests deeper than ``limit`` levels.

    Brackets inside string literals do not count.  The scan does not
    validate the JSON: on malformed text (an unterminated string) it may
    count brackets the parser would reject anyway.

    Parameters
    ----------
    text : str
        The JSON document.
    limit : int
        Deepest allowed nesting (levels), default :data:`MAX_NESTING_DEPTH`.

    Returns
    -------
    (line, column) or None
        1-based position of the bracket that opens level ``limit + 1``;
        ``None`` when the text nests at most ``limit`` levels.

    Notes
    -----
    Vectorised over the UTF-8 bytes: escapes are dropped, every byte but
    quotes and brackets is deleted (``bytes.translate``), the quotes split
    what is left into strings and the rest, and the depth is the cumulative
    sum of +1 per opening and -1 per closing bracket outside strings.
    Linear in ``len(text)``: about 0.08 s of CPU for 17 MB (200,000
    spheres), a twelfth of what ``json.loads`` takes.  Only a refused text is
    scanned again, token by token, for the position.
    """
    raw = text.encode("utf-8")
    if b"\\" in raw:  # drop escaped backslashes, then escaped quotes (left to right, as JSON)
        raw = raw.replace(b"\\\\", b"").replace(b'\\"', b"")
    kept = np.frombuffer(raw.translate(None, _NOT_STRUCTURE), dtype=np.uint8)
    if kept.size <= limit:
        return None
    quote = kept == ord('"')
    steps = _STEP[kept]
    steps[np.cumsum(quote, dtype=np.int32) % 2 == 1] = 0  # inside a string
    if int(np.cumsum(steps, dtype=np.int32).max()) <= limit:
        return None
    depth = 0  # the error path: locate the bracket that opens level limit + 1
    for m in _TOKEN.finditer(text):
        tok = m.group()
        if tok in "[{":
            depth += 1
            if depth > limit:
                pos = m.start()
                return text.count("\n", 0, pos) + 1, pos - (text.rfind("\n", 0, pos) + 1) + 1
        elif tok in "]}":
            depth -= 1
    return None  # pragma: no cover - the vectorised scan said otherwise


def value_depth(value: Any, limit: int = MAX_NESTING_DEPTH) -> int:
    """Nesting depth of a parsed document, without recursion.

    Shared sub-documents (YAML aliases) are visited once, and a document
    that contains itself counts as infinitely deep.

    Parameters
    ----------
    value : object
        Lists, tuples and mappings of scalars.
    limit : int
        The search stops as soon as the depth exceeds ``limit``.

    Returns
    -------
    int
        The depth (0 for a scalar), or ``limit + 1`` as soon as it is known
        to exceed ``limit`` (a self-containing document included).
    """
    if not isinstance(value, (list, tuple, Mapping)):
        return 0
    done: dict[int, int] = {}  # id -> depth of a finished container
    active: set[int] = set()  # containers on the current path
    stack: list[tuple[Any, Any]] = [(value, iter(_children(value)))]
    active.add(id(value))
    best = [0]  # deepest child seen so far, per stack level
    while stack:
        node, it = stack[-1]
        child = next(it, _END)
        if child is _END:
            stack.pop()
            active.discard(id(node))
            d = best.pop() + 1
            done[id(node)] = d
            if d > limit:
                return limit + 1
            if best:
                best[-1] = max(best[-1], d)
            continue
        if not isinstance(child, (list, tuple, Mapping)):
            continue
        key = id(child)
        if key in active:
            return limit + 1
        if key in done:
            best[-1] = max(best[-1], done[key])
            continue
        if len(stack) >= limit:
            return limit + 1
        active.add(key)
        stack.append((child, iter(_children(child))))
        best.append(0)
    return done[id(value)]


_END = object()


def _children(value: Any) -> Any:
    if isinstance(value, Mapping):
        for k, v in value.items():
            yield k
            yield v
    else:
        yield from value
