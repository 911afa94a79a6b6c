"""Which people the robot's sensor sees: a 2D angular occlusion test per frame.

The sensor at ``sensor_xy`` sweeps beams every ``resolution_rad`` (the simulated LiDAR's
azimuth step). People are discs of ``radius_m``; walls are segments. Every person is drawn
into a 1D depth buffer over the beams (the beams whose centres fall inside the person's
angular interval ``bearing +- asin(r / d)``, at least the beam of their bearing, each at the
range where the beam enters the disc); a wall segment gives each beam its intersection range.
A person's beam is **unobstructed** when no other disc and no wall is nearer along it.

Partial occlusion rule: a person is visible when at least ``min_visible`` of their beams
(their angular width) are unobstructed; the default 0.5 is "the side nearer the centre line
is in view": with one occluder from one side, it hides the person once it covers their
bearing. The sensor inside a disc sees that person (range 0). Everything is numpy over the
(person, beam) pairs (a few thousand per frame): no loop over people or pairs.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

F64 = NDArray[np.float64]


@dataclass(frozen=True)
class Occlusion:
    """The occlusion model of one sensor: body radius, walls (m, 2, 2), partial rule, beam step."""

    radius_m: float
    walls: F64 = field(default_factory=lambda: np.zeros((0, 2, 2)))
    min_visible: float = 0.5
    resolution_rad: float = float(np.deg2rad(0.2))

    def visible(self, sensor_xy: F64, pos: F64) -> NDArray[np.bool_]:
        """Whether each person at ``pos`` (n, 2) is seen from ``sensor_xy`` (the partial rule above)."""
        frac = visible_fraction(sensor_xy, pos, self.radius_m, self.walls, self.resolution_rad)
        out: NDArray[np.bool_] = frac >= self.min_visible - 1e-12
        return out


def _beams_of(d: F64, b: F64, a: F64, res: float, nb: int) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
    """First beam (unwrapped) and beam count of each angular interval ``b +- a``."""
    lo = np.ceil((b - a) / res - 0.5).astype(np.int64)
    hi = np.floor((b + a) / res - 0.5).astype(np.int64)
    empty = hi < lo  # narrower than a beam: the beam holding the bearing
    lo = np.where(empty, np.floor(b / res).astype(np.int64), lo)
    cnt = np.where(empty, 1, np.minimum(hi - lo + 1, nb))
    return lo, cnt


def wall_ranges(sensor_xy: F64, theta: F64, walls: F64) -> F64:
    """Range (m) along each beam direction ``theta`` to the nearest wall segment (inf: none)."""
    if len(walls) == 0 or len(theta) == 0:
        return np.full(len(theta), np.inf)
    u = np.stack([np.cos(theta), np.sin(theta)], -1)[:, None, :]  # (k, 1, 2)
    p, e = walls[None, :, 0, :] - sensor_xy, (walls[:, 1, :] - walls[:, 0, :])[None]  # (1, m, 2)
    den = u[..., 0] * e[..., 1] - u[..., 1] * e[..., 0]  # cross(u, e)
    with np.errstate(divide="ignore", invalid="ignore"):
        t = (p[..., 0] * e[..., 1] - p[..., 1] * e[..., 0]) / den  # along the beam
        s = (p[..., 0] * u[..., 1] - p[..., 1] * u[..., 0]) / den  # along the segment
    hit = (np.abs(den) > 1e-12) & (t > 0) & (s >= 0) & (s <= 1)
    out: F64 = np.where(hit, t, np.inf).min(axis=1)
    return out


def visible_fraction(sensor_xy: F64, pos: F64, radius_m: float, walls: F64, resolution_rad: float) -> F64:
    """The unobstructed share (0..1) of each person's beams from ``sensor_xy`` (module docstring)."""
    pos = np.asarray(pos, dtype=np.float64).reshape(-1, 2)
    n = len(pos)
    if n == 0:
        return np.zeros(0)
    nb = max(1, int(round(2 * np.pi / resolution_rad)))
    res = 2 * np.pi / nb
    rel = pos - np.asarray(sensor_xy, dtype=np.float64)
    d = np.hypot(rel[:, 0], rel[:, 1])
    b = np.arctan2(rel[:, 1], rel[:, 0])
    inside = d <= radius_m
    a = np.arcsin(np.clip(radius_m / np.maximum(d, 1e-12), 0.0, 1.0))
    lo, cnt = _beams_of(d, b, a, res, nb)
    offs = np.r_[0, np.cumsum(cnt)[:-1]]
    who = np.repeat(np.arange(n), cnt)
    k = lo[who] + (np.arange(int(cnt.sum())) - offs[who])
    delta = (k + 0.5) * res - b[who]
    dw = d[who]
    h2 = np.maximum(radius_m**2 - (dw * np.sin(delta)) ** 2, 0.0)
    rng = np.where(inside[who], 0.0, np.maximum(dw * np.cos(delta) - np.sqrt(h2), 0.0))
    beam = np.mod(k, nb)
    depth = np.full(nb, np.inf)
    np.minimum.at(depth, beam, rng)
    used, back = np.unique(beam, return_inverse=True)
    wall = wall_ranges(np.asarray(sensor_xy, dtype=np.float64), (used + 0.5) * res, np.asarray(walls, np.float64))
    clear = (rng <= depth[beam] + 1e-9) & (rng < wall[back])
    frac: F64 = np.bincount(who, weights=clear.astype(np.float64), minlength=n) / cnt
    return np.where(inside, 1.0, frac)
