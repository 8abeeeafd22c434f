"""Time-parameterised trajectories given by samples.

A :class:`SampledTrajectory` holds times, positions, velocities and
accelerations (SI units, ENU) -- what a time-optimal retiming such as TOPPRA
produces -- and interpolates between them.  Its dictionary form is the
``trajectory`` object of ``spec/result.md``::

    {"t": [...], "position": [[...], ...], "velocity": [[...], ...], "acceleration": [[...], ...]}

Core type: imports only numpy (and trajopt.core.arrays).
"""

from __future__ import annotations

import bisect
from typing import Any

import numpy as np

from trajopt.core.arrays import readonly_copy as _readonly

__all__ = ["SampledTrajectory"]

_KEYS = ("t", "position", "velocity", "acceleration")


class SampledTrajectory:
    """A trajectory through samples ``(t_i, p_i, v_i, a_i)``, ``i = 0 .. n-1``.

    Between two samples, with ``h = t_{i+1} - t_i`` and ``u = (t - t_i) / h``,
    the position is the cubic Hermite interpolant of positions and
    velocities, written in Bezier form

    .. math:: p(t) = \\sum_{k=0}^{3} B_{k,3}(u) P_k, \\quad
              P_0 = p_i,\\ P_1 = p_i + \\tfrac{h}{3} v_i,\\
              P_2 = p_{i+1} - \\tfrac{h}{3} v_{i+1},\\ P_3 = p_{i+1},

    so ``p(t_i) = p_i`` and ``p'(t_i) = v_i``; the velocity (``order=1``) is
    the derivative of that interpolant (quadratic per interval) and the
    acceleration (``order=2``) is the *linear* interpolant of the stored
    accelerations, not the second derivative of the Hermite cubic (which is
    discontinuous at the samples).

    The stored accelerations are data: the motion is the Hermite cubic, and
    :func:`trajopt.certify` judges speed, acceleration, curvature and pitch on
    that cubic's own derivatives (``p''`` is linear on each interval), and
    reports stored accelerations that disagree with it (``stored_accel``).

    The control points of every interval and of its derivative are computed
    once, at construction, so an evaluation is one binary search and a few
    multiply-adds (one time: a pure-Python search and four vector
    operations; a batch: vectorised ``searchsorted``).

    Parameters
    ----------
    t : array_like, shape (n,)
        Strictly increasing times in seconds, ``n >= 2``.
    position, velocity, acceleration : array_like, shape (n, d)
        Metres, m/s and m/s^2.

    Raises
    ------
    ValueError
        On a malformed shape, non-finite values or times that do not increase.
    """

    def __init__(self, t: Any, position: Any, velocity: Any, acceleration: Any) -> None:
        tt = np.asarray(t, dtype=float)
        if tt.ndim != 1 or tt.shape[0] < 2:
            raise ValueError(f"t must have shape (n,) with n >= 2, got {tt.shape}")
        if not np.all(np.isfinite(tt)) or np.any(np.diff(tt) <= 0.0):
            raise ValueError("t must be finite and strictly increasing")
        arrays = {}
        for name, value in (
            ("position", position),
            ("velocity", velocity),
            ("acceleration", acceleration),
        ):
            a = np.asarray(value, dtype=float)
            if a.ndim != 2 or a.shape[0] != tt.shape[0] or a.shape[1] < 1:
                raise ValueError(f"{name} must have shape ({tt.shape[0]}, d), got {a.shape}")
            if not np.all(np.isfinite(a)):
                raise ValueError(f"{name} must be finite")
            arrays[name] = a
        dims = {a.shape[1] for a in arrays.values()}
        if len(dims) != 1:
            raise ValueError("position, velocity and acceleration must have the same dimension")
        self._t = _readonly(tt)
        self._p = _readonly(arrays["position"])
        self._v = _readonly(arrays["velocity"])
        self._a = _readonly(arrays["acceleration"])
        # Precomputed per interval (evaluation is a search plus a few multiply-adds):
        # the Hermite cubic's Bezier control points and its derivative's, d/dt.
        self._h = np.diff(self._t)
        self._ctrl = self._hermite_control()
        self._dctrl = 3.0 * np.diff(self._ctrl, axis=1) / self._h[:, None, None]
        self._span = (float(self._t[0]), float(self._t[-1]))
        self._tlist = self._t.tolist()

    # -- attributes -------------------------------------------------------------------------
    @property
    def t(self) -> np.ndarray:
        """Sample times (s), shape (n,), read-only."""
        return self._t

    @property
    def position(self) -> np.ndarray:
        """Sample positions (m), shape (n, d), read-only."""
        return self._p

    @property
    def velocity(self) -> np.ndarray:
        """Sample velocities (m/s), shape (n, d), read-only."""
        return self._v

    @property
    def acceleration(self) -> np.ndarray:
        """Sample accelerations (m/s^2), shape (n, d), read-only."""
        return self._a

    @property
    def dim(self) -> int:
        """Dimension d."""
        return int(self._p.shape[1])

    @property
    def duration(self) -> float:
        """``t_{n-1} - t_0`` in seconds."""
        return float(self._t[-1] - self._t[0])

    def __len__(self) -> int:
        return int(self._t.shape[0])

    def __repr__(self) -> str:
        return f"SampledTrajectory(samples={len(self)}, duration={self.duration:.6g} s, dim={self.dim})"

    # -- evaluation -------------------------------------------------------------------------
    def _times(self, t: Any) -> tuple[np.ndarray, bool]:
        t0, t1 = self._span
        slack = 1e-9 * max(t1 - t0, 1.0)
        arr = np.asarray(t, dtype=float)
        scalar = arr.ndim == 0
        arr = np.atleast_1d(arr)
        if arr.ndim != 1:
            raise ValueError(f"t must be a scalar or a 1-D array, got shape {arr.shape}")
        if arr.size and not (
            np.isfinite(arr).all() and arr.min() >= t0 - slack and arr.max() <= t1 + slack
        ):
            raise ValueError(f"t must lie in [{t0:.6g}, {t1:.6g}] s")
        return np.minimum(np.maximum(arr, t0), t1), scalar

    def _hermite_control(self) -> np.ndarray:
        h = np.diff(self._t)[:, None]
        p, v = self._p, self._v
        ctrl = np.stack([p[:-1], p[:-1] + h * v[:-1] / 3.0, p[1:] - h * v[1:] / 3.0, p[1:]], axis=1)
        ctrl.setflags(write=False)
        return ctrl

    def hermite_control(self) -> np.ndarray:
        """Bezier control points of the Hermite cubic of every interval, shape (n - 1, 4, d).

        Computed once at construction; the array is read-only.
        """
        return self._ctrl

    def bezier_pieces(self) -> list[tuple[float, float, np.ndarray]]:
        """The position interpolant as ``(t_i, t_{i+1}, Bezier control points (4, d))`` triples."""
        ctrl = self.hermite_control()
        return [(float(self._t[i]), float(self._t[i + 1]), ctrl[i]) for i in range(len(self) - 1)]

    def __call__(self, t: Any, order: int = 0) -> np.ndarray:
        """Position (``order=0``), velocity (1) or acceleration (2) at time(s) ``t``.

        Parameters
        ----------
        t : float or array_like, shape (m,)
            Times in ``[t_0, t_{n-1}]`` (values within 1e-9 of the duration
            outside are clipped).
        order : {0, 1, 2}

        Returns
        -------
        numpy.ndarray, shape (d,) for a scalar t, else (m, d)

        Raises
        ------
        ValueError
            On a time outside the trajectory or another order.
        """
        if order not in (0, 1, 2):
            raise ValueError(f"order must be 0, 1 or 2, got {order}")
        if isinstance(t, (float, int)) and not isinstance(t, bool):
            return self._at(float(t), order)
        tt, scalar = self._times(t)
        idx = np.searchsorted(self._t, tt, side="right") - 1
        np.minimum(np.maximum(idx, 0, out=idx), len(self) - 2, out=idx)
        u = (tt - self._t[idx]) / self._h[idx]
        np.minimum(np.maximum(u, 0.0, out=u), 1.0, out=u)
        v = 1.0 - u
        if order == 2:
            out = v[:, None] * self._a[idx] + u[:, None] * self._a[idx + 1]
        elif order == 1:
            c = self._dctrl[idx]  # (m, 3, d): Bernstein form of the velocity
            out = (v * v)[:, None] * c[:, 0] + (2.0 * u * v)[:, None] * c[:, 1]
            out += (u * u)[:, None] * c[:, 2]
        else:
            c = self._ctrl[idx]  # (m, 4, d)
            uv = u * v
            out = (v * v * v)[:, None] * c[:, 0] + (3.0 * uv * v)[:, None] * c[:, 1]
            out += (3.0 * uv * u)[:, None] * c[:, 2] + (u * u * u)[:, None] * c[:, 3]
        return out[0] if scalar else out

    def _at(self, t: float, order: int) -> np.ndarray:
        """One time: the same formulas as :meth:`__call__` without array overhead."""
        t0, t1 = self._span
        slack = 1e-9 * max(t1 - t0, 1.0)
        if not t0 - slack <= t <= t1 + slack:  # also false for nan
            raise ValueError(f"t must lie in [{t0:.6g}, {t1:.6g}] s")
        t = min(max(t, t0), t1)
        i = min(max(bisect.bisect_right(self._tlist, t) - 1, 0), len(self) - 2)
        u = min(max((t - self._tlist[i]) / (self._tlist[i + 1] - self._tlist[i]), 0.0), 1.0)
        v = 1.0 - u
        if order == 2:
            return v * self._a[i] + u * self._a[i + 1]
        if order == 1:
            c = self._dctrl[i]
            return (v * v) * c[0] + (2.0 * u * v) * c[1] + (u * u) * c[2]
        c = self._ctrl[i]
        return (
            (v * v * v) * c[0]
            + (3.0 * u * v * v) * c[1]
            + (3.0 * u * u * v) * c[2]
            + (u * u * u) * c[3]
        )

    def sample(self, dt: float) -> SampledTrajectory:
        """Resample at ``t_0, t_0 + dt, ...`` and always ``t_{n-1}``.

        Parameters
        ----------
        dt : float
            Time step in seconds, > 0.

        Returns
        -------
        SampledTrajectory
            Positions and velocities from the Hermite interpolant, accelerations
            from the linear one.

        Raises
        ------
        ValueError
            If ``dt`` is not a finite positive number.
        """
        if not np.isfinite(dt) or dt <= 0.0:
            raise ValueError(f"dt must be > 0, got {dt!r}")
        t0, t1 = float(self._t[0]), float(self._t[-1])
        n = int(np.floor((t1 - t0) / dt + 1e-9))
        times = t0 + dt * np.arange(n + 1)
        times = times[times < t1 - 1e-9 * dt]
        times = np.append(times, t1)
        return SampledTrajectory(times, self(times, 0), self(times, 1), self(times, 2))

    # -- dictionary form --------------------------------------------------------------------
    def to_dict(self) -> dict[str, Any]:
        """The ``trajectory`` object of ``spec/result.md``."""
        return {
            "t": self._t.tolist(),
            "position": self._p.tolist(),
            "velocity": self._v.tolist(),
            "acceleration": self._a.tolist(),
        }

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> SampledTrajectory:
        """Inverse of :meth:`to_dict`.

        Raises
        ------
        ValueError
            On a missing key or invalid samples.
        """
        if not isinstance(data, dict):
            raise ValueError(f"a trajectory must be an object, got {type(data).__name__}")
        missing = [k for k in _KEYS if k not in data]
        if missing:
            raise ValueError(f"trajectory is missing {', '.join(missing)}")
        return cls(data["t"], data["position"], data["velocity"], data["acceleration"])

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, SampledTrajectory):
            return NotImplemented
        return all(
            np.array_equal(a, b)
            for a, b in zip(
                (self._t, self._p, self._v, self._a),
                (other._t, other._p, other._v, other._a),
                strict=True,
            )
        )

    __hash__ = None  # type: ignore[assignment]
