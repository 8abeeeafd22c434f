"""Test session set-up: the on-disk hull cache of this session is its own (hermetic tests)."""

from __future__ import annotations

import os
import tempfile


def pytest_configure(config: object) -> None:
    # Every scene a test loads reads and writes its polytopes' faces here, not in the
    # user's ~/.cache/trajopt (subprocesses inherit it); tests of the cache set their own.
    if "TRAJOPT_CACHE_DIR" not in os.environ:
        os.environ["TRAJOPT_CACHE_DIR"] = tempfile.mkdtemp(prefix="trajopt-test-cache-")
