"""Sampling a ``FlowField`` between its frames along the crowd's motion (semi-Lagrangian).

``FlowField.sample`` interpolates linearly in time at fixed points: between two frames
``ta < t < tb`` it mixes frame ``a`` and frame ``b`` at the same place. A pedestrian moves
up to about 1 m between frames 0.4-0.8 s apart, so at a fixed point frame ``b`` may
already hold somebody else (a walker coming the other way who will be there at ``tb``),
and the mix stalls or turns a particle that is following its own track (measured in
``docs/validation.md``: the tails of the reconstruction).

Here the velocity ``c`` at ``(p, t)`` is the one consistent with both frames *along the
motion*: the parcel now at ``p`` was at ``p - (t - ta) c`` at ``ta`` and will be at
``p + (tb - t) c`` at ``tb``, so

    c = (1 - w) F_a(p - (t - ta) c) + w F_b(p + (tb - t) c),    w = (t - ta) / (tb - ta).

It is solved by a fixed-point iteration started from the better of ``F_a(p)`` and
``F_b(p)`` (the one with the smaller residual after one step), then ``iterations`` more
steps. At a frame's stamp this is the frame itself, for a uniform or steady field it is
the linear interpolation, and a single walker's velocity is carried along their path
between frames instead of being smeared over the two places they occupy. Outside the
recorded span times clamp as in ``FlowField.sample``.

:class:`AdvectedSampler` computes exactly what ``FlowField.sample`` would at the two frame
stamps (same bilinear weights, same order of operations, 0 outside the grid), but gathers
``u`` and ``v`` of both frames at once from a cached ``(2, cells, 2)`` array, evaluates the
two starting candidates together, and does no per-call time search beyond one
``searchsorted``: 3 gathers per velocity instead of 8 ``FlowField.sample`` calls
(32 bilinear interpolations). ``docs/validation.md`` shows the before/after.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from .field import FlowField, bilinear_rows, frame_of


class AdvectedSampler:
    """``sample_advected`` for one field, with the two frames of the current interval cached.

    Calls in ascending time (an integration) reuse the stacked frames until the interval
    changes; any order is correct."""

    def __init__(self, field: FlowField, iterations: int = 1) -> None:
        self.field = field
        self.iterations = max(0, int(iterations))
        self.times = np.asarray(field.times, dtype=np.float64)
        g = field.grid
        self._geom = (float(g.x0), float(g.y0), float(g.resolution), int(g.nx), int(g.ny))
        self._key: tuple[int, int] | None = None
        self._uv: np.ndarray = np.zeros((2, 0, 2), dtype=np.float32)

    def _stamp_frame(self, ts: float) -> int:
        """The frame ``FlowField.sample`` returns at a frame stamp ``ts`` (its weight is 0 or 1 there)."""
        times, T = self.times, len(self.times)
        k1 = int(np.clip(np.searchsorted(times, ts, side="right"), 1, T - 1))
        k0 = k1 - 1
        span = times[k1] - times[k0]
        w = (ts - times[k0]) / span if span > 0 else 0.0
        return k1 if w >= 1.0 else k0

    def _frames(self, ka: int, kb: int) -> np.ndarray:
        if self._key != (ka, kb):
            f = self.field
            uv = np.empty((2, f.grid.ny * f.grid.nx, 2), dtype=np.float32)
            for j, k in enumerate((ka, kb)):
                uv[j, :, 0] = frame_of(f.u, k).ravel()
                uv[j, :, 1] = frame_of(f.v, k).ravel()
            self._uv, self._key = uv, (ka, kb)
        return self._uv

    def _bilinear(self, uv: np.ndarray, which: np.ndarray, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        """(m, 2) velocity of frame ``which`` (0 = a, 1 = b) at points; as ``FlowField.sample``."""
        return bilinear_rows(lambda cells: uv[which, cells], self._geom, x, y)

    def __call__(self, x: Any, y: Any, t: float) -> tuple[np.ndarray, np.ndarray]:
        """Velocity (u, v) at points ``(x, y)`` at time ``t`` (module docstring)."""
        field = self.field
        x = np.asarray(x, dtype=np.float64).ravel()
        y = np.asarray(y, dtype=np.float64).ravel()
        times = self.times
        n_frames = len(times)
        if n_frames < 2 or not times[0] < t < times[-1]:
            return field.sample(x, y, t)
        k1 = int(np.clip(np.searchsorted(times, t, side="right"), 1, n_frames - 1))
        ta, tb = float(times[k1 - 1]), float(times[k1])
        if not tb > ta or t <= ta:
            return field.sample(x, y, t)
        w = (t - ta) / (tb - ta)
        back, ahead = t - ta, tb - t
        uv = self._frames(self._stamp_frame(ta), self._stamp_frame(tb))
        n = len(x)
        # rows [0, n) sample frame a, rows [n, 2n) frame b
        which1 = np.repeat(np.array([0, 1]), n)
        start = self._bilinear(uv, which1, np.concatenate([x, x]), np.concatenate([y, y]))
        start_a, start_b = start[:n], start[n:]
        # one step from both candidates at once: frame a behind (2n points), frame b ahead (2n points)
        which2 = np.repeat(np.array([0, 1]), 2 * n)
        xx, yy = np.concatenate([x, x]), np.concatenate([y, y])
        px = np.concatenate([xx - back * start[:, 0], xx + ahead * start[:, 0]])
        py = np.concatenate([yy - back * start[:, 1], yy + ahead * start[:, 1]])
        got = self._bilinear(uv, which2, px, py)
        nxt = (1.0 - w) * got[: 2 * n] + w * got[2 * n:]
        next_a, next_b = nxt[:n], nxt[n:]
        use_a = np.linalg.norm(next_a - start_a, axis=1) <= np.linalg.norm(next_b - start_b, axis=1)
        c = np.where(use_a[:, None], next_a, next_b)
        for _ in range(self.iterations):
            got = self._bilinear(uv, which1, np.concatenate([x - back * c[:, 0], x + ahead * c[:, 0]]),
                                 np.concatenate([y - back * c[:, 1], y + ahead * c[:, 1]]))
            c = (1.0 - w) * got[:n] + w * got[n:]
        return c[:, 0], c[:, 1]


def sample_advected(
    field: FlowField, x: np.ndarray, y: np.ndarray, t: float, iterations: int = 1
) -> tuple[np.ndarray, np.ndarray]:
    """Velocity (u, v) at points ``(x, y)`` (arrays of one shape) at time ``t`` (one scalar),
    interpolated between the two frames around ``t`` along the motion (module docstring).
    For many calls on one field, keep an :class:`AdvectedSampler`."""
    return AdvectedSampler(field, iterations)(x, y, t)
