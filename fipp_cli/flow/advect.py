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
recorded span times clamp as in ``FlowField.sample``. Only ``FlowField.sample`` is used.
"""

from __future__ import annotations

import numpy as np

from .field import FlowField


def _frame(field: FlowField, x: np.ndarray, y: np.ndarray, tk: float) -> np.ndarray:
    u, v = field.sample(x, y, tk)
    return np.stack([u, v], axis=1)


def sample_advected(
    field: FlowField, x: np.ndarray, y: np.ndarray, t: float, iterations: int = 1
) -> tuple[np.ndarray, np.ndarray]:
    """Velocity (u, v) at points ``(x, y)`` (arrays of one shape) at time ``t`` (one scalar),
    interpolated between the two frames around ``t`` along the motion (module docstring)."""
    x = np.asarray(x, dtype=np.float64).ravel()
    y = np.asarray(y, dtype=np.float64).ravel()
    times = np.asarray(field.times, dtype=np.float64)
    n_frames = len(times)
    if n_frames < 2 or not times[0] < t < times[-1]:
        return field.sample(x, y, t)
    k1 = int(np.clip(np.searchsorted(times, t, side="right"), 1, n_frames - 1))
    ta, tb = float(times[k1 - 1]), float(times[k1])
    if not tb > ta or t <= ta:
        return field.sample(x, y, t)
    w = (t - ta) / (tb - ta)
    back, ahead = t - ta, tb - t

    def step(c: np.ndarray) -> np.ndarray:
        before = _frame(field, x - back * c[:, 0], y - back * c[:, 1], ta)
        after = _frame(field, x + ahead * c[:, 0], y + ahead * c[:, 1], tb)
        result: np.ndarray = (1.0 - w) * before + w * after
        return result

    start_a, start_b = _frame(field, x, y, ta), _frame(field, x, y, tb)
    next_a, next_b = step(start_a), step(start_b)
    use_a = np.linalg.norm(next_a - start_a, axis=1) <= np.linalg.norm(next_b - start_b, axis=1)
    c = np.where(use_a[:, None], next_a, next_b)
    for _ in range(max(0, iterations)):
        c = step(c)
    return c[:, 0], c[:, 1]
