"""The retimed trajectory: the curve flown with TOPPRA's piecewise-constant path acceleration.

On grid interval ``k`` (arc lengths ``sigma_k .. sigma_{k+1}``, start time
``t_k``) the path acceleration ``u_k`` is constant, so with ``tau = t - t_k``

.. math:: \\sigma(t) = \\sigma_k + \\dot\\sigma_k \\tau + \\tfrac12 u_k \\tau^2, \\qquad
          \\dot\\sigma^2 = x_k + 2 u_k (\\sigma - \\sigma_k),

and the motion is ``p(t) = c(s(sigma(t)))`` on the curve itself (``s(sigma)``
by :meth:`~trajopt.timing.geometry.PathTable.invert`), with

.. math:: \\dot p = T \\dot\\sigma, \\qquad \\ddot p = T u_k + K \\dot\\sigma^2 .

Interval durations are ``2 Delta sigma_k / (sdot_k + sdot_{k+1})`` (exact for a
constant ``u_k``).  Units: m, s, m/s, m/s^2.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from trajopt.core.trajectory import SampledTrajectory
from trajopt.timing.geometry import PathTable, chord_tangents, frame

__all__ = ["TimedTrajectory", "hermite_figures", "hermite_pieces"]


def _unit(v: np.ndarray) -> np.ndarray:
    n = np.linalg.norm(v, axis=-1, keepdims=True)
    return np.where(n > 0.0, v / np.where(n > 0.0, n, 1.0), 0.0)


class TimedTrajectory:
    """A time parameterisation of a curve: ``__call__(t, order)``, ``duration``, ``sample(dt)``.

    Built by :func:`trajopt.retime`; not meant to be constructed by hand.

    Parameters
    ----------
    table : PathTable
        The curve's arc-length table on the final grid.
    x : numpy.ndarray, shape (N + 1,)
        Squared speeds at the grid points (m^2/s^2).
    u : numpy.ndarray, shape (N,)
        Path acceleration on every interval (m/s^2).
    length : float
        Arc length (m).
    """

    def __init__(self, table: PathTable, x: np.ndarray, u: np.ndarray, length: float) -> None:
        self._table = table
        gi = table.grid_index
        self._s = table.s[gi]
        self._sigma = table.sigma[gi]
        self._x = np.maximum(np.asarray(x, dtype=float), 0.0)
        self._u = np.asarray(u, dtype=float)
        self._length = float(length)
        self._speed_max = float(table.speed_s.max())
        sd = np.sqrt(self._x)
        dsig = np.diff(self._sigma)
        den = sd[:-1] + sd[1:]
        with np.errstate(divide="ignore", invalid="ignore"):
            dt = np.where(den > 0.0, 2.0 * dsig / den, np.where(dsig > 0.0, np.inf, 0.0))
        if not np.all(np.isfinite(dt)):
            raise ValueError("the profile stops inside an interval: no finite duration")
        self._t = np.concatenate([[0.0], np.cumsum(dt)])
        self._sd = sd

    # -- attributes -------------------------------------------------------------------------
    @property
    def duration(self) -> float:
        """Total time (s)."""
        return float(self._t[-1])

    @property
    def dim(self) -> int:
        """Dimension d."""
        return int(self._table.T.shape[1])

    @property
    def grid_times(self) -> np.ndarray:
        """Times of the grid points (s), shape (N + 1,)."""
        return self._t.copy()

    @property
    def grid_s(self) -> np.ndarray:
        """The curve's parameters ``s`` of the grid points, shape (N + 1,)."""
        to_s = getattr(self._table.curve, "to_s", None)
        return to_s(self._s) if to_s is not None else self._s.copy()

    @property
    def grid_sigma(self) -> np.ndarray:
        """Arc lengths of the grid points (m), shape (N + 1,)."""
        return self._sigma.copy()

    @property
    def grid_speed(self) -> np.ndarray:
        """Speeds at the grid points (m/s), shape (N + 1,)."""
        return self._sd.copy()

    @property
    def path_accel(self) -> np.ndarray:
        """Constant path acceleration of every grid interval (m/s^2), shape (N,)."""
        return self._u.copy()

    @property
    def length(self) -> float:
        """Arc length of the path (m)."""
        return self._length

    def __repr__(self) -> str:
        return (
            f"TimedTrajectory(duration={self.duration:.6g} s, length={self._length:.6g} m, "
            f"grid={self._s.shape[0] - 1}, dim={self.dim})"
        )

    # -- evaluation -------------------------------------------------------------------------
    def _state(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(interval k, sigma, sigma_dot^2)`` at times ``t``."""
        n = self._u.shape[0]
        k = np.clip(np.searchsorted(self._t, t, side="right") - 1, 0, n - 1)
        tau = np.maximum(t - self._t[k], 0.0)
        off = self._sd[k] * tau + 0.5 * self._u[k] * tau * tau
        off = np.clip(off, 0.0, self._sigma[k + 1] - self._sigma[k])
        # sdot = sdot_k + u tau (the same as x_k + 2 u off, better conditioned near rest)
        sd = np.clip(self._sd[k] + self._u[k] * tau, 0.0, None)
        return k, self._sigma[k] + off, sd * sd

    def __call__(self, t: Any, order: int = 0) -> np.ndarray:
        """Position (``order=0``, m), velocity (1, m/s) or acceleration (2, m/s^2) at ``t``.

        Parameters
        ----------
        t : float or array_like, shape (m,)
            Times in ``[0, duration]`` (within 1e-9 of it; clipped).
        order : {0, 1, 2}

        Returns
        -------
        numpy.ndarray, shape (d,) for a scalar t, else (m, d)

        Raises
        ------
        ValueError
            On another order or a time outside the trajectory.
        """
        if order not in (0, 1, 2):
            raise ValueError(f"order must be 0, 1 or 2, got {order}")
        arr = np.asarray(t, dtype=float)
        scalar = arr.ndim == 0
        arr = np.atleast_1d(arr)
        if arr.ndim != 1:
            raise ValueError(f"t must be a scalar or a 1-D array, got shape {arr.shape}")
        slack = 1e-9 * max(self.duration, 1.0)
        if arr.size and not (
            np.all(np.isfinite(arr)) and arr.min() >= -slack and arr.max() <= self.duration + slack
        ):
            raise ValueError(f"t must lie in [0, {self.duration:.6g}] s")
        arr = np.clip(arr, 0.0, self.duration)
        k, sig, xx = self._state(arr)
        s = self._table.invert(sig)
        if order == 0:
            out = self._table.curve(s, 0)
        else:
            _, T, K, _, _ = frame(
                self._table.curve, s, self._length, speed_max=self._speed_max, cap=False
            )
            if order == 1:
                out = T * np.sqrt(xx)[:, None]
            else:
                out = T * self._u[k][:, None] + K * xx[:, None]
        return out[0] if scalar else out

    def sample(self, dt: float) -> SampledTrajectory:
        """Samples at ``0, dt, 2 dt, ...`` and always ``duration``, as a SampledTrajectory.

        Positions, velocities and accelerations are this trajectory's own.
        For the result file prefer :meth:`to_sampled` (samples at the grid,
        whose Hermite interpolant keeps the limits).

        Raises
        ------
        ValueError
            If ``dt`` is not a finite positive number or the trajectory has
            no duration.
        """
        if not np.isfinite(dt) or dt <= 0.0:
            raise ValueError(f"dt must be > 0, got {dt!r}")
        if self.duration <= 0.0:
            raise ValueError("the trajectory has zero duration")
        n = int(np.floor(self.duration / dt + 1e-9))
        times = dt * np.arange(n + 1)
        times = times[times < self.duration - 1e-9 * dt]
        times = np.append(times, self.duration)
        return SampledTrajectory(times, self(times, 0), self(times, 1), self(times, 2))

    def to_sampled(self, per_interval: Any = 4) -> SampledTrajectory:
        """Samples at every grid point and ``per_interval - 1`` points between (equal in time).

        Each Hermite cubic of the result lies inside one grid interval, where
        the path acceleration is constant, so its own speed and acceleration
        follow the trajectory's closely; :func:`trajopt.retime` picks the
        counts per interval so that they keep the limits
        (:func:`hermite_figures`) and stores them in its result.  Stored
        accelerations are the trajectory's (at a grid point: the mean of the
        two one-sided values).

        Parameters
        ----------
        per_interval : int or array_like of int, shape (N,)
            Samples per grid interval (>= 1), one count or one per interval.
        """
        return self._samples(per_interval)[0]

    def _samples(self, per_interval: Any) -> tuple[SampledTrajectory, np.ndarray]:
        """:meth:`to_sampled` and the grid interval of every Hermite piece."""
        n = self._u.shape[0]
        counts = np.broadcast_to(np.asarray(per_interval), (n,)).astype(int)
        if np.any(counts < 1):
            raise ValueError("per_interval must be >= 1")
        start = np.concatenate([[0], np.cumsum(counts)])
        total = int(start[-1])
        k = np.append(np.repeat(np.arange(n), counts), n - 1)
        j = np.append(np.arange(total) - np.repeat(start[:-1], counts), 0)
        frac = j / np.append(np.repeat(counts, counts), 1)
        dt = np.diff(self._t)
        t = self._t[k] + dt[k] * frac
        gidx = start.copy()
        t[gidx] = self._t
        tau = t - self._t[k]
        off = self._sd[k] * tau + 0.5 * self._u[k] * tau * tau
        off = np.clip(off, 0.0, self._sigma[k + 1] - self._sigma[k])
        sq = np.clip(self._sd[k] + self._u[k] * tau, 0.0, None)
        sq[gidx] = self._sd
        xx = sq * sq
        s = self._table.invert(self._sigma[k] + off)
        s[gidx] = self._s
        pos = self._table.curve(s, 0)
        _, T, K, _, stop = frame(
            self._table.curve, s, self._length, speed_max=self._speed_max, cap=False
        )
        vel = T * sq[:, None]
        acc = T * self._u[k][:, None] + K * xx[:, None]
        # grid points: mean of the one-sided accelerations; at a stop (no tangent)
        # the tangents of the two sides are taken just beside it
        g = np.arange(n + 1)
        u_left = self._u[np.clip(g - 1, 0, n - 1)]
        u_right = self._u[np.clip(g, 0, n - 1)]
        Tl = T[gidx].copy()
        Tr = T[gidx].copy()
        sharp = stop[gidx] | self._table.stop[self._table.grid_index]
        if np.any(sharp):
            sg = self._s[sharp]
            left = self._s[np.maximum(g[sharp] - 1, 0)]
            right = self._s[np.minimum(g[sharp] + 1, n)]
            Tl[sharp], Tr[sharp] = chord_tangents(self._table.curve, sg, left, right)
        Kl = self._table.K_left
        acc[gidx] = (
            0.5 * (Tl * u_left[:, None] + Tr * u_right[:, None])
            + 0.5 * (Kl + K[gidx]) * xx[gidx, None]
        )
        keep = np.concatenate([[True], np.diff(t) > 1e-12 * max(self.duration, 1e-300)])
        if not keep[-1]:  # keep the end sample itself, drop its twin before it
            keep[-1] = True
            keep[np.flatnonzero(keep)[-2]] = False
        tr = SampledTrajectory(t[keep], pos[keep], vel[keep], acc[keep])
        return tr, k[keep][:-1]


def hermite_figures(tr: SampledTrajectory) -> tuple[float, float, float]:
    """``(speed bound, max acceleration, stored-acceleration error)`` of the Hermite cubics.

    The same construction as :func:`trajopt.certify` (from the samples):
    the speed bound is the largest norm of the velocity's Bernstein control
    points (an upper bound of ``|p'|`` on every piece), the acceleration is
    exact (``p''`` is linear on each piece), and the error is the largest
    distance of a stored acceleration from the segment between the one-sided
    ``p''(t_i-)`` and ``p''(t_i+)``.
    """
    sp, ac, err = hermite_pieces(tr)
    return float(sp.max()), float(ac.max()), float(err.max())


def hermite_pieces(tr: SampledTrajectory) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per piece: speed bound and largest acceleration; per sample: stored-acceleration error.

    See :func:`hermite_figures` (its maxima).
    """
    ctrl = tr.hermite_control()
    h = np.diff(tr.t)
    d1 = 3.0 * np.diff(ctrl, axis=1) / h[:, None, None]
    speed = np.max(np.linalg.norm(d1, axis=2), axis=1)
    r = 6.0 * (ctrl[:, 2:] - 2.0 * ctrl[:, 1:-1] + ctrl[:, :-2]) / (h**2)[:, None, None]
    accel = np.max(np.linalg.norm(r, axis=2), axis=1)
    a = np.asarray(tr.acceleration, dtype=float)
    left = np.concatenate([r[:1, 0], r[:, 1]])
    right = np.concatenate([r[:, 0], r[-1:, 1]])
    e = right - left
    len2 = np.einsum("ij,ij->i", e, e)
    w = np.clip(np.einsum("ij,ij->i", a - left, e) / np.where(len2 > 0.0, len2, 1.0), 0.0, 1.0)
    err = np.linalg.norm(a - left - w[:, None] * e, axis=1)
    return speed, accel, err
