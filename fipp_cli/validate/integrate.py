"""Moving many pedestrians at once through a velocity field (RK4 or RK2), vectorised.

Every particle has its own start and end on one shared, ascending time axis; one step
advances all particles active on that interval together (numpy over particles, a Python
loop only over time steps).
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from typing import Literal

import numpy as np

from ..config.extract import ExtractConfig
from ..errors import BadInputError, UsageError
from ..flow.advect import AdvectedSampler
from ..flow.between import TrackedSampler, ViewMask
from ..flow.field import FlowField
from ..tracks import Tracks

#: ``velocity(p, t, idx) -> (m, 2)``: velocity of particles ``idx`` at positions ``p`` (m, 2), time ``t`` (s).
VelocityFn = Callable[[np.ndarray, float, np.ndarray], np.ndarray]



#: most integration substeps one integration may take (a guard against stamps far apart)
MAX_SUBSTEPS = 2e7

def field_velocity(
    field: FlowField, time: Literal["linear", "hold", "advect", "tracks"] = "linear",
    sampling: Literal["plain", "normalised"] = "plain",
    tracks: Tracks | None = None, extract: ExtractConfig | None = None, view: ViewMask | None = None,
) -> VelocityFn:
    """The velocity function of a flow field (its ``sample``; 0 outside the grid).

    ``time="linear"`` interpolates linearly between frames (``FlowField.sample``);
    ``"hold"`` uses the latest frame at or before ``t`` (a frame rules until the next one);
    ``"advect"`` interpolates between frames along the motion (``fipp_cli.flow.advect``);
    ``"tracks"`` evaluates the extractor's model between frames with the people of ``tracks``
    (the rows the field was built from) where they are at ``t`` (``fipp_cli.flow.between``;
    needs ``tracks`` and ``extract``, the settings the field was built with).
    ``sampling="plain"`` mixes unknown cells in as 0 (``FlowField.sample``);
    ``"normalised"`` divides by the interpolated known share (normalised convolution), so
    only known cells contribute (0 where none is).
    """
    times = np.asarray(field.times, dtype=np.float64)
    tracked = None
    if time == "tracks":
        if tracks is None or extract is None:
            raise UsageError("validate.time_sampling: tracks needs the tracks and the extract settings of the field")
        tracked = TrackedSampler(field, tracks, extract, view)
    conf = known_sampler(field) if sampling == "normalised" and tracked is None else None
    advected = AdvectedSampler(field) if time == "advect" else None

    def vel(p: np.ndarray, t: float, idx: np.ndarray) -> np.ndarray:
        if time == "hold" and len(times):
            k = max(int(np.searchsorted(times, t + 1e-12, side="right")) - 1, 0)
            t = float(times[k])
        if tracked is not None:
            u, v = tracked(p[:, 0], p[:, 1], t)
        elif advected is not None:
            u, v = advected(p[:, 0], p[:, 1], t)
        else:
            u, v = field.sample(p[:, 0], p[:, 1], t)
        out = np.stack([u, v], axis=1)
        c = None
        if conf is not None:
            c = conf(p, t)
        elif tracked is not None and sampling == "normalised":
            c = tracked.known_share(p[:, 0], p[:, 1], t)
        if c is not None:
            out = np.where((c > 1e-3)[:, None], out / np.maximum(c, 1e-3)[:, None], 0.0)
        return out

    return vel


def known_sampler(field: FlowField) -> Callable[[np.ndarray, float], np.ndarray]:
    """Bilinear 'known' share in [0, 1] at points (how much of the field there is an estimate)."""
    aux = FlowField(
        field.grid,
        field.times,
        field.known.astype(np.float32),
        np.zeros(field.known.shape, dtype=np.float32),
        field.known,
    )

    def conf(p: np.ndarray, t: float) -> np.ndarray:
        c, _ = aux.sample(p[:, 0], p[:, 1], t)
        result: np.ndarray = np.clip(c, 0.0, 1.0)
        return result

    return conf


def integrate_paths(
    velocity: VelocityFn,
    starts: np.ndarray,
    t_axis: np.ndarray,
    start_idx: np.ndarray,
    end_idx: np.ndarray,
    method: Literal["rk4", "rk2"] = "rk4",
    max_step_s: float = 0.1,
) -> np.ndarray:
    """Integrate particles through ``velocity``; positions (n, K, 2) at every axis stamp.

    Particle ``i`` starts at ``starts[i]`` at ``t_axis[start_idx[i]]`` and is moved until
    ``t_axis[end_idx[i]]``; entries outside ``[start_idx[i], end_idx[i]]`` are NaN. Gaps
    between stamps longer than ``max_step_s`` are split into equal substeps.
    """
    starts = np.asarray(starts, dtype=np.float64).reshape(-1, 2)
    start_idx = np.asarray(start_idx, dtype=np.int64)
    n, K = len(starts), len(t_axis)
    out = np.full((n, K, 2), np.nan)
    if n == 0 or K == 0:
        return out
    out[np.arange(n), start_idx] = starts
    for k, act, q in _march(velocity, starts, t_axis, start_idx, end_idx, method, max_step_s):
        out[act, k] = q
    return out


def integrate_rows(
    velocity: VelocityFn,
    starts: np.ndarray,
    t_axis: np.ndarray,
    start_idx: np.ndarray,
    end_idx: np.ndarray,
    row_k: np.ndarray,
    offsets: np.ndarray,
    method: Literal["rk4", "rk2"] = "rk4",
    max_step_s: float = 0.1,
) -> np.ndarray:
    """``integrate_paths`` kept only at each particle's own stamps: positions (R, 2).

    Particle ``i`` is recorded at the stamps ``row_k[offsets[i]:offsets[i+1]]`` (ascending,
    within ``[start_idx[i], end_idx[i]]``): memory in those rows, not particles x stamps. The
    same steps as ``integrate_paths``, so the same numbers bit for bit.
    """
    starts = np.asarray(starts, dtype=np.float64).reshape(-1, 2)
    start_idx = np.asarray(start_idx, dtype=np.int64)
    row_k = np.asarray(row_k, dtype=np.int64)
    offsets = np.asarray(offsets, dtype=np.int64)
    n, R = len(starts), len(row_k)
    out = np.full((R, 2), np.nan)
    if n == 0 or R == 0 or len(t_axis) == 0:
        return out
    ptr = offsets[:-1].copy()  # the next row to fill of every particle
    end = offsets[1:]

    def record(idx: np.ndarray, k: np.ndarray | int, q: np.ndarray) -> None:
        at = ptr[idx]
        hit = (at < end[idx]) & (row_k[np.minimum(at, R - 1)] == k)
        out[at[hit]] = q[hit]
        ptr[idx[hit]] += 1

    record(np.arange(n), start_idx, starts)
    for k, act, q in _march(velocity, starts, t_axis, start_idx, end_idx, method, max_step_s):
        record(act, k, q)
    return out


def _march(
    velocity: VelocityFn,
    starts: np.ndarray,
    t_axis: np.ndarray,
    start_idx: np.ndarray,
    end_idx: np.ndarray,
    method: str,
    max_step_s: float,
) -> Iterator[tuple[int, np.ndarray, np.ndarray]]:
    """The stepping of ``integrate_paths``: after each axis interval ``k - 1 -> k``, yields
    ``(k, active particles, their positions at t_axis[k])``."""
    t_axis = np.asarray(t_axis, dtype=np.float64)
    start_idx = np.asarray(start_idx, dtype=np.int64)
    end_idx = np.asarray(end_idx, dtype=np.int64)
    if method not in ("rk4", "rk2"):
        raise ValueError(f"unknown integrator {method!r}")
    p = starts.copy()
    k_first, k_last = int(start_idx.min()), int(end_idx.max())
    spans = np.diff(np.asarray(t_axis, dtype=np.float64)[k_first:k_last + 1])
    with np.errstate(over="ignore", invalid="ignore"):
        steps = float(np.sum(np.maximum(1.0, np.ceil(spans / max_step_s - 1e-9))))
    if not steps <= MAX_SUBSTEPS:
        raise BadInputError(
            f"integrating these tracks would take {steps:.3g} steps of at most validate.max_step_s = {max_step_s:g} s "
            f"over {float(spans.sum()):.4g} s, more than the guard of {MAX_SUBSTEPS:g}; the stamps are too far apart "
            "(raise validate.max_step_s, or check the table's --dt)")
    for k in range(k_first, k_last):
        act = np.flatnonzero((start_idx <= k) & (end_idx > k))
        if act.size == 0:
            continue
        span = t_axis[k + 1] - t_axis[k]
        nsub = max(1, int(np.ceil(span / max_step_s - 1e-9)))
        h = span / nsub
        q = p[act]
        for s in range(nsub):
            t = t_axis[k] + s * h
            if method == "rk4":
                k1 = velocity(q, t, act)
                k2 = velocity(q + 0.5 * h * k1, t + 0.5 * h, act)
                k3 = velocity(q + 0.5 * h * k2, t + 0.5 * h, act)
                # the end stage is sampled just inside the step, so a field held constant
                # between frames is integrated with the frame that rules this step
                k4 = velocity(q + h * k3, t + h * (1.0 - 1e-9), act)
                q = q + (h / 6.0) * (k1 + 2 * k2 + 2 * k3 + k4)
            else:
                k1 = velocity(q, t, act)
                k2 = velocity(q + 0.5 * h * k1, t + 0.5 * h, act)
                q = q + h * k2
        p[act] = q
        yield k + 1, act, q
