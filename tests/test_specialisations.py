"""Compile-time structure: one specialisation per compiled function, few entry points.

numba compiles a function once per distinct tuple of argument types, and
read-only arrays, non-contiguous arrays and literal constants are distinct
types: the first run of the old code compiled 89 functions (``add_node``
four times, the whole point and segment kernel chain twice because the
pruner passed read-only waypoints, ...).  These tests run the pipeline in a
fresh process with an empty numba cache (only a cold compile populates the
callees' dispatchers) and count.  No timing is asserted; the figures are
``trajopt bench startup``'s.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap

import numpy as np
import pytest

MODULES = (
    "trajopt.world.kernels",
    "sampling.tree",
    "sampling.rrt",
    "sampling.bidirectional",
    "sampling.apf",
    "sampling.dynamic_rrt",
    "sampling.pruning",
)

PROBE = textwrap.dedent(
    """
    import importlib, json, sys
    from numba.core.registry import CPUDispatcher
    from trajopt.pipeline import run_pipeline
    from trajopt.scenes import load_builtin

    MODULES = json.loads(sys.argv[1])
    scene = load_builtin(sys.argv[2])
    statuses = [run_pipeline(scene, planner=p, seed=0, budget=5.0, smoother="none")["status"] for p in sys.argv[3:]]
    counts = {}
    for name in MODULES:
        mod = importlib.import_module(name)
        for attr, obj in vars(mod).items():
            if isinstance(obj, CPUDispatcher) and obj.__module__ == name and obj.overloads:
                counts[name + "." + attr] = [str(s) for s in obj.overloads]
    print(json.dumps({"statuses": statuses, "counts": counts}))
    """
)


@pytest.fixture(scope="module")
def cold_run(tmp_path_factory: pytest.TempPathFactory) -> dict:
    """Compile everything ``sat-rrt`` and ``improved-rrt-star`` need, from an empty cache."""
    cache = tmp_path_factory.mktemp("numba-cache")
    env = dict(os.environ, NUMBA_CACHE_DIR=str(cache))
    out = subprocess.run(
        [
            sys.executable,
            "-c",
            PROBE,
            json.dumps(MODULES),
            "paper001-3d-simple",
            "sat-rrt",
            "improved-rrt-star",
        ],
        env=env,
        capture_output=True,
        text=True,
        check=True,
        timeout=1800,
    )
    return json.loads(out.stdout.strip().splitlines()[-1])


def test_pipeline_runs(cold_run: dict) -> None:
    assert all(s in ("ok", "approximate") for s in cold_run["statuses"]), cold_run["statuses"]


def test_every_compiled_function_has_one_specialisation(cold_run: dict) -> None:
    many = {k: v for k, v in cold_run["counts"].items() if len(v) != 1}
    assert not many, f"functions compiled more than once: {json.dumps(many, indent=1)[:4000]}"


def test_the_compiled_functions_are_few(cold_run: dict) -> None:
    # the planners' chunks and the pruner are the entry points; the kernels
    # they share are compiled once each; everything else is inlined
    compiled = set(cold_run["counts"])
    assert {
        "sampling.bidirectional.bidir_chunk",
        "sampling.rrt._grow_chunk",
        "sampling.pruning._prune_into",
    } <= compiled
    assert len(compiled) <= 16, sorted(compiled)


# --------------------------------------------------------------------------- numpy builders


def _grid_fill_reference(ilo, ihi, st, glo, inv, gs):  # type: ignore[no-untyped-def]
    """The compiled fill of the old code, as plain Python loops (the definition)."""
    from trajopt.world.kernels import _cidx

    cidx = _cidx.py_func
    n, d = ilo.shape
    ocl = np.zeros((n, 3), np.int64)
    och = np.zeros((n, 3), np.int64)
    cells: dict[int, list[int]] = {}
    for j in st:
        for k in range(d):
            ocl[j, k] = cidx(ilo[j, k], glo[k], inv, gs[k])
            och[j, k] = cidx(ihi[j, k], glo[k], inv, gs[k])
        for c0 in range(ocl[j, 0], och[j, 0] + 1):
            for c1 in range(ocl[j, 1], och[j, 1] + 1):
                for c2 in range(ocl[j, 2], och[j, 2] + 1):
                    cells.setdefault((c0 * gs[1] + c1) * gs[2] + c2, []).append(int(j))
    ncell = int(np.prod(gs))
    ptr = np.zeros(ncell + 1, np.int64)
    items: list[int] = []
    for c in range(ncell):
        items.extend(cells.get(c, []))
        ptr[c + 1] = len(items)
    return ptr, np.array(items, np.int64), ocl, och


@pytest.mark.parametrize("block", [5, 1 << 15])  # pairs per block: many blocks, one block
@pytest.mark.parametrize("dim", [2, 3])
@pytest.mark.parametrize("seed", range(4))
def test_numpy_grid_fill_matches_the_loop_definition(
    dim: int, seed: int, block: int, monkeypatch: pytest.MonkeyPatch
) -> None:
    from trajopt.world import kernels
    from trajopt.world.kernels import _grid_count, _grid_fill

    monkeypatch.setattr(kernels, "_FILL_BLOCK", block)
    rng = np.random.default_rng(seed)
    n = 40
    lo = rng.uniform(-5.0, 5.0, size=(n, dim))
    hi = lo + rng.uniform(0.01, 3.0, size=(n, dim))
    st = np.sort(rng.choice(n, size=30, replace=False)).astype(np.int64)
    glo = np.zeros(3)
    glo[:dim] = lo[st].min(axis=0)
    gs = np.ones(3, np.int64)
    gs[:dim] = rng.integers(1, 9, size=dim)
    inv = float(rng.uniform(0.3, 2.0))
    got = _grid_fill(lo, hi, st, glo, inv, gs)
    want = _grid_fill_reference(lo, hi, st, glo, inv, gs)
    for g, w in zip(got, want, strict=True):
        np.testing.assert_array_equal(g, w)
    assert _grid_count(lo, hi, st, glo, inv, gs) == want[1].size


@pytest.mark.parametrize("dim", [2, 3])
def test_numpy_grid_index_matches_the_compiled_rebuild(dim: int) -> None:
    from sampling.tree import Tree, index_grid, rebuild_grid

    rng = np.random.default_rng(dim)
    tree = Tree(dim, np.zeros(dim), np.full(dim, 10.0), cap=256)
    tree.add_root(np.full(dim, 5.0))
    a = tree.arrays
    n = 200
    a.pos[1:n] = rng.uniform(-1.0, 11.0, size=(n - 1, dim))  # some outside the box
    a.parent[1:n] = 0
    a.in_grid[1:n] = rng.random(n - 1) < 0.8
    a.meta[0] = n
    index_grid(a)
    head, nxt, ng = a.grid_head.copy(), a.cell_next[:n].copy(), int(a.meta[1])
    a.grid_head.fill(7)
    a.cell_next[:n] = 7
    rebuild_grid(a)
    np.testing.assert_array_equal(a.grid_head, head)
    np.testing.assert_array_equal(a.cell_next[:n][a.in_grid[:n]], nxt[a.in_grid[:n]])
    assert int(a.meta[1]) == ng == int(a.in_grid[:n].sum())


def test_tree_growth_keeps_the_nodes_and_the_grid() -> None:
    from sampling.tree import Tree, nearest

    rng = np.random.default_rng(0)
    tree = Tree(3, np.zeros(3), np.ones(3), cap=16)
    tree.add_root(np.full(3, 0.5))
    pts = rng.uniform(0.0, 1.0, size=(40, 3))
    a = tree.arrays
    a.pos[1:16] = pts[:15]
    a.parent[1:16] = 0
    a.in_grid[1:16] = True
    a.meta[0] = 16
    from sampling.tree import index_grid

    index_grid(a)
    q = rng.uniform(0.0, 1.0, size=(20, 3))
    before = [int(nearest(a, x)) for x in q]
    tree.reserve(100)  # grows: copies the nodes, re-indexes a grid of another size
    b = tree.arrays
    assert tree.cap >= 116 and tree.n == 16
    np.testing.assert_array_equal(b.pos[:16], a.pos[:16])
    assert [int(nearest(b, x)) for x in q] == before
