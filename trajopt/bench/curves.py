"""``trajopt bench curves``: curve evaluation and arc length against scipy, in one run.

Two cubic 3D B-splines of 27 knot spans (30 control points, clamped uniform
knots): a *path-like* curve (a polyline of 5 waypoints through 30 control
points with 0.5 m noise) and a *random walk* (unit Gaussian steps: sharp
turns and near-cusps, the hard case for the length quadrature).  On each:

1. evaluation of values and derivatives of orders 1-3 at a batch of 1,000
   random ``s``: :class:`trajopt.core.curve.BSplineCurve` against
   :class:`scipy.interpolate.BSpline` on the same knots and control points
   (its compiled de Boor; the peer a user would pick);
2. one point at a time (a Python float);
3. the sparse basis matrix of the 1,000 points: ``BSplineCurve.basis``
   against ``scipy.interpolate.BSpline.design_matrix`` (order 0);
4. ``length()`` on a new curve object (nothing cached on it; the extraction
   operator of the knot vector is cached per knot vector, the situation of a
   solver that moves control points on fixed knots), and *cold* (that cache
   cleared too), against the scipy route: ``scipy.integrate.quad`` of
   ``|BSpline.derivative()(u)|`` on every knot span with the same relative
   tolerance (1e-10).  The two lengths must agree to 1e-9.

Times are CPU times (``time.process_time``): the median over repeats of a
loop of calls, after a warm-up call.  The ratio is scipy's time over ours
(> 1: trajopt is faster).  Every value is checked against scipy first.

Run from any checkout: the rows that need an API the checkout lacks are left
out (``PYTHONPATH=/other/tree python trajopt/bench/curves.py`` times an older
tree with the same code).
"""

from __future__ import annotations

import functools
import itertools
import time
from collections.abc import Callable
from typing import Any

import numpy as np

#: Batch size of the evaluation rows.
BATCH = 1_000
#: Knot spans of the benchmark curves.
SPANS = 27
#: Relative tolerance of both length computations.
LENGTH_RTOL = 1e-10


def bench_curves(spans: int = SPANS, seed: int = 0) -> dict[str, np.ndarray]:
    """Control points (m, 3) of the two benchmark curves, ``m = spans + 3``."""
    rng = np.random.default_rng(seed)
    m = spans + 3
    way = np.array(
        [
            [0.0, 0.0, 0.0],
            [40.0, 10.0, 5.0],
            [80.0, -20.0, 10.0],
            [120.0, 30.0, 12.0],
            [160.0, 0.0, 8.0],
        ]
    )
    tt = np.linspace(0.0, 1.0, m)
    path = np.stack([np.interp(tt, np.linspace(0.0, 1.0, 5), way[:, k]) for k in range(3)], axis=1)
    path += rng.normal(scale=0.5, size=(m, 3))
    walk = np.cumsum(rng.normal(size=(m, 3)), axis=0)
    return {"path-like": path, "random walk": walk}


def _cpu_time(fn: Callable[[], Any], inner: int, repeats: int) -> float:
    """Median CPU seconds of one call (loops of ``inner`` calls, ``repeats`` times)."""
    fn()
    samples = []
    for _ in range(repeats):
        t0 = time.process_time()
        for _ in range(inner):
            fn()
        samples.append((time.process_time() - t0) / inner)
    return float(np.median(samples))


def _scipy_length(spl: Any, edges: np.ndarray, rtol: float) -> float:
    from scipy.integrate import quad

    der = spl.derivative()
    total = 0.0
    for a, b in itertools.pairwise(edges):
        val, _ = quad(
            lambda u: float(np.linalg.norm(der(u))), a, b, epsabs=0.0, epsrel=rtol, limit=200
        )
        total += val
    return total


def measure(quick: bool = False) -> list[tuple[str, str, str, str, str, str]]:
    """The rows ``(measure, trajopt, scipy, ratio, target, verdict)``."""
    rows: list[tuple[str, str, str, str, str, str]] = []
    s = np.random.default_rng(1).uniform(0.0, 1.0, BATCH)
    for name, pts in bench_curves().items():
        rows += _measure_curve(name, pts, s, quick)
    return rows


def _measure_curve(
    name: str, pts: np.ndarray, s: np.ndarray, quick: bool
) -> list[tuple[str, str, str, str, str, str]]:
    from scipy.interpolate import BSpline

    from trajopt.core.curve import BSplineCurve

    repeats = 3 if quick else 9
    n_eval = 10 if quick else 40
    rows = []
    c = BSplineCurve(pts, degree=3)
    spl = BSpline(c.knots, c.control_points, 3)
    u0, u1 = c.domain
    u = u0 + s * (u1 - u0)
    big = 1.0 + float(np.abs(pts).max())
    for order in range(4):
        ref = spl(u, nu=order) * (u1 - u0) ** order
        if not np.allclose(c(s, order), ref, rtol=0.0, atol=1e-9 * big * 100**order):
            raise RuntimeError(f"{name}: order-{order} values disagree with scipy")
        t_ours = _cpu_time(functools.partial(c, s, order), n_eval, repeats)
        t_peer = _cpu_time(functools.partial(spl, u, nu=order), n_eval, repeats)
        rows.append(
            (
                f"{name}: evaluate order {order}, batch of {BATCH:,}",
                f"{t_ours / BATCH * 1e6:.3f} µs/pt",
                f"{t_peer / BATCH * 1e6:.3f} µs/pt",
                f"{t_peer / t_ours:.2f}",
                "<= 2 µs/pt",
                _verdict(t_ours / BATCH <= 2e-6),
            )
        )
    x = float(s[0])
    t_ours = _cpu_time(lambda: c(x), 50 * n_eval, repeats)
    t_peer = _cpu_time(lambda: spl(u0 + x * (u1 - u0)), 50 * n_eval, repeats)
    rows.append(
        (
            f"{name}: evaluate one point (float)",
            f"{t_ours * 1e6:.2f} µs",
            f"{t_peer * 1e6:.2f} µs",
            f"{t_peer / t_ours:.2f}",
            "",
            "",
        )
    )
    if hasattr(c, "basis"):
        bm = c.basis(s, sparse=True)
        dm = BSpline.design_matrix(u, c.knots, 3)
        if not np.allclose(bm @ pts, dm @ pts, rtol=0.0, atol=1e-9 * big):
            raise RuntimeError(f"{name}: basis matrices disagree with scipy")
        t_ours = _cpu_time(lambda: c.basis(s, sparse=True), n_eval, repeats)
        t_peer = _cpu_time(lambda: BSpline.design_matrix(u, c.knots, 3), n_eval, repeats)
        rows.append(
            (
                f"{name}: sparse basis matrix, {BATCH:,} x {pts.shape[0]}",
                f"{t_ours * 1e6:.0f} µs",
                f"{t_peer * 1e6:.0f} µs",
                f"{t_peer / t_ours:.2f}",
                "",
                "",
            )
        )
    edges = np.unique(c.knots[(c.knots >= u0) & (c.knots <= u1)])
    ref_len = _scipy_length(spl, edges, LENGTH_RTOL)
    got_len = BSplineCurve(pts, degree=3).length(rtol=LENGTH_RTOL)
    if abs(got_len - ref_len) > 1e-9 * ref_len:
        raise RuntimeError(f"{name}: length {got_len!r} disagrees with scipy's {ref_len!r}")
    t_peer = _cpu_time(lambda: _scipy_length(spl, edges, LENGTH_RTOL), 1, max(1, repeats // 2))
    t_ours = _cpu_time(
        lambda: BSplineCurve(pts, degree=3).length(rtol=LENGTH_RTOL), n_eval, repeats
    )
    rows.append(
        (
            f"{name}: length() of a new curve, {SPANS} spans (rtol 1e-10)",
            f"{t_ours * 1e3:.3f} ms",
            f"{t_peer * 1e3:.2f} ms",
            f"{t_peer / t_ours:.1f}",
            "< 1 ms",
            _verdict(t_ours < 1e-3) + f" (ΔL/L = {abs(got_len - ref_len) / ref_len:.1e})",
        )
    )
    try:
        from trajopt.core.bspline_ops import _extraction
    except ImportError:  # an older tree
        return rows

    def cold() -> float:
        _extraction.cache_clear()
        return BSplineCurve(pts, degree=3).length(rtol=LENGTH_RTOL)

    t_cold = _cpu_time(cold, n_eval, repeats)
    rows.append(
        (
            f"{name}: length(), extraction cache cleared too",
            f"{t_cold * 1e3:.3f} ms",
            f"{t_peer * 1e3:.2f} ms",
            f"{t_peer / t_cold:.1f}",
            "< 1 ms",
            _verdict(t_cold < 1e-3),
        )
    )
    return rows


def run(quick: bool = False) -> str:
    """Run the suite, print and return the Markdown report."""
    rows = measure(quick)
    cols = ("measure", "trajopt", "scipy", "ratio scipy/trajopt", "target", "verdict")
    title = "trajopt bench curves" + (" (quick)" if quick else "")
    text = f"## {title}\n\n| " + " | ".join(cols) + " |\n|" + "---|" * len(cols) + "\n"
    text += "\n".join("| " + " | ".join(r) + " |" for r in rows) + "\n"
    try:
        from rich.console import Console
        from rich.table import Table
    except ImportError:  # pragma: no cover - rich is a dependency of the CLI
        print(text)
        return text
    table = Table(title=title)
    for col in cols:
        table.add_column(col)
    for r in rows:
        table.add_row(*r)
    Console().print(table)
    return text


def _verdict(ok: bool) -> str:
    return "met" if ok else "NOT met"


if __name__ == "__main__":  # pragma: no cover - timing an older tree with this file
    import sys

    run(quick="--quick" in sys.argv)
