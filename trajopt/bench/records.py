"""Per-run benchmark records as JSON lines: append-only, resumable, nothing lost.

Every benchmark run is one JSON object on one line, with a ``"key"`` that
names the run completely (suite, scene and its fingerprint, implementation,
planner, budget, stop rule, seed).  A suite asks :meth:`RunLog.run` for each
key: a key already in the file is returned as recorded, otherwise the run is
executed and its record appended at once (``write`` + ``flush`` +
``os.fsync``).  So an interrupted suite (Ctrl-C, a crash, a killed job) loses
at most the run in progress, and running it again resumes where it stopped
without repeating or duplicating a run.  Inside :meth:`RunLog.deferred_sync`
the ``fsync`` waits for the end of the block (a timed loop: the sync puts the
process to sleep and resumes it with cold caches, which the next timed run
would pay); the records are still written and flushed at once, so a killed
process loses nothing, only a machine crash may lose the block's records.

A torn last line (the process was killed in the middle of a write) is
ignored when the file is read, and the next append starts on a fresh line,
so the file stays one valid object per line apart from that fragment.  When
a key occurs more than once (two processes appended the same run) the first
record wins.

Values are made JSON-safe on the way out: numpy scalars become Python
numbers, arrays lists, and non-finite floats ``null`` (strict JSON has no
``NaN`` or ``Infinity``).
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["RunLog", "default_path", "json_safe"]


def default_path(suite: str, quick: bool = False, root: str | os.PathLike[str] = ".") -> Path:
    """``<root>/trajopt-out/bench/<suite>[-quick].jsonl``."""
    name = f"{suite}-quick.jsonl" if quick else f"{suite}.jsonl"
    return Path(root) / "trajopt-out" / "bench" / name


def json_safe(value: Any) -> Any:
    """``value`` with numpy types converted and non-finite floats as ``None``."""
    if isinstance(value, dict):
        return {str(k): json_safe(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [json_safe(v) for v in value]
    if isinstance(value, np.ndarray):
        return json_safe(value.tolist())
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    if isinstance(value, (int, np.integer)):
        return int(value)
    if isinstance(value, (float, np.floating)):
        v = float(value)
        return v if math.isfinite(v) else None
    if value is None or isinstance(value, str):
        return value
    return str(value)


class RunLog:
    """An append-only JSON-lines file of run records, indexed by ``key``.

    Parameters
    ----------
    path : str or os.PathLike
        The file; created (with its directories) on the first append.
    fresh : bool
        Delete an existing file first (start over instead of resuming).

    Attributes
    ----------
    path : pathlib.Path
    skipped_lines : int
        Lines of the existing file that were not valid records (a torn last
        line, or garbage); they are ignored.
    """

    def __init__(self, path: str | os.PathLike[str], fresh: bool = False) -> None:
        self.path = Path(path)
        self._index: dict[str, dict[str, Any]] = {}
        self.skipped_lines = 0
        self._defer = 0  # nesting depth of deferred_sync
        self._unsynced = False
        if fresh and self.path.exists():
            self.path.unlink()
        self._load()

    def _load(self) -> None:
        if not self.path.exists():
            return
        with open(self.path, encoding="utf-8") as fh:
            for line in fh:
                if not line.strip():
                    continue
                try:
                    rec = json.loads(line)
                except json.JSONDecodeError:
                    self.skipped_lines += 1
                    continue
                if not isinstance(rec, dict) or not isinstance(rec.get("key"), str):
                    self.skipped_lines += 1
                    continue
                self._index.setdefault(rec["key"], rec)

    def __contains__(self, key: object) -> bool:
        return key in self._index

    def __len__(self) -> int:
        return len(self._index)

    def __iter__(self) -> Iterator[dict[str, Any]]:
        return iter(self._index.values())

    def get(self, key: str) -> dict[str, Any] | None:
        """The record of ``key``, or ``None``."""
        return self._index.get(key)

    def append(self, record: dict[str, Any]) -> dict[str, Any]:
        """Write ``record`` (which must carry a string ``"key"``) as one line, durably.

        Returns the JSON-safe record as stored.  A record whose key is already
        present is not written again (the stored one is returned).

        Raises
        ------
        ValueError
            ``record`` has no string ``"key"``.
        """
        key = record.get("key")
        if not isinstance(key, str):
            raise ValueError(f"record: must have a string 'key', got {key!r}")
        if key in self._index:
            return self._index[key]
        safe = json_safe(record)
        line = json.dumps(safe, sort_keys=True, allow_nan=False) + "\n"
        self.path.parent.mkdir(parents=True, exist_ok=True)
        with open(self.path, "a+b") as fh:
            if fh.tell() > 0:
                fh.seek(-1, os.SEEK_END)
                if fh.read(1) != b"\n":  # a torn line from a killed writer
                    fh.write(b"\n")
            fh.write(line.encode("utf-8"))
            fh.flush()
            if self._defer:
                self._unsynced = True
            else:
                os.fsync(fh.fileno())
        self._index[key] = safe
        return safe

    @contextmanager
    def deferred_sync(self) -> Iterator[None]:
        """Within the block, appends are written and flushed but synced once, at its end.

        For timed loops (see the module docstring); blocks nest, the outermost syncs.
        """
        self._defer += 1
        try:
            yield
        finally:
            self._defer -= 1
            if not self._defer and self._unsynced:
                self._unsynced = False
                with open(self.path, "rb") as fh:
                    os.fsync(fh.fileno())

    def run(self, key: str, fn: Callable[[], dict[str, Any]]) -> dict[str, Any]:
        """The record of ``key``: from the file, or by calling ``fn()`` and appending.

        ``fn`` returns the record without its key; it is added.
        """
        got = self._index.get(key)
        if got is not None:
            return got
        rec = dict(fn())
        rec["key"] = key
        return self.append(rec)
