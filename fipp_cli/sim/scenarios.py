"""Scenario layouts: the walled area, where pedestrians start and where they head, and
the robot's pose over time.

Coordinates are metres in ``map``; the area is the rectangle ``[x0, x1] x [y0, y1]``
bounded by four walls. Flow scenarios recycle pedestrians: one who reaches the far end
of their lane leaves through a "door" and a new pedestrian (new id) enters at the
start of a lane, so the flow keeps going and every id has one continuous trajectory.

=============  =================================================================
chaotic        everyone walks to a random goal anywhere in the area, then another
single-flow    everyone walks +x along the whole width
double-flow    two opposing flows side by side: y > 0 walks +x, y < 0 walks -x
intersection   two perpendicular lanes crossing at the centre: +x and +y
replay         positions come from a real trajectory table (no social forces)
=============  =================================================================
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..config.simulate import CrowdConfig

DOOR_CLEARANCE_M = 0.8


@dataclass(frozen=True)
class Area:
    """The walled rectangle; walls are its four sides."""

    x0: float
    y0: float
    x1: float
    y1: float

    @property
    def center(self) -> tuple[float, float]:
        """Centre of the rectangle (m)."""
        return (0.5 * (self.x0 + self.x1), 0.5 * (self.y0 + self.y1))

    def walls(self) -> np.ndarray:
        """Wall segments (4, 2, 2): start and end point of each side."""
        c = np.array([[self.x0, self.y0], [self.x1, self.y0], [self.x1, self.y1], [self.x0, self.y1]])
        return np.stack([c, np.roll(c, -1, axis=0)], axis=1)


@dataclass(frozen=True)
class Group:
    """Pedestrians sharing a flow: a direction (unit vector) and the lane they spawn in.

    ``direction`` None means chaotic (random goals). The lane is the box
    ``lane_min..lane_max`` (x, y) they spawn and walk in.
    """

    direction: tuple[float, float] | None
    lane_min: tuple[float, float]
    lane_max: tuple[float, float]


def area_for(cfg: CrowdConfig) -> Area:
    """The generated scenarios' area, centred on the origin."""
    hx, hy = 0.5 * cfg.area_length_m, 0.5 * cfg.area_width_m
    return Area(-hx, -hy, hx, hy)


def groups_for(scenario: str, area: Area, cfg: CrowdConfig) -> list[Group]:
    """The flow groups of a generated scenario (pedestrians are split evenly among them)."""
    m = DOOR_CLEARANCE_M
    lo = (area.x0 + m, area.y0 + m)
    hi = (area.x1 - m, area.y1 - m)
    cx, cy = area.center
    if scenario == "chaotic":
        return [Group(None, lo, hi)]
    if scenario == "single-flow":
        return [Group((1.0, 0.0), lo, hi)]
    if scenario == "double-flow":
        gap = 0.0
        return [
            Group((1.0, 0.0), (lo[0], cy + gap), hi),
            Group((-1.0, 0.0), lo, (hi[0], cy - gap)),
        ]
    if scenario == "intersection":
        w = 0.5 * cfg.lane_width_m
        return [
            Group((1.0, 0.0), (lo[0], cy - w), (hi[0], cy + w)),
            Group((0.0, 1.0), (cx - w, lo[1]), (cx + w, hi[1])),
        ]
    raise ValueError(f"no generated layout for scenario {scenario!r}")


def group_of_each(n: int, groups: list[Group]) -> np.ndarray:
    """Group index of each of ``n`` pedestrians (round robin, so groups differ by <= 1)."""
    return np.arange(n) % len(groups)


# -- the robot -----------------------------------------------------------------------


@dataclass(frozen=True)
class RobotPath:
    """A static pose, or a closed rounded-rectangle loop driven at constant speed.

    ``pose(t)`` returns ``(x, y, yaw)`` of ``base_link`` in ``map`` (yaw along the path).
    """

    motion: str
    center: tuple[float, float]
    half: tuple[float, float]
    corner_m: float
    speed_mps: float
    static_pose: tuple[float, float, float]

    def pose(self, t: np.ndarray | float) -> np.ndarray:
        """Poses (..., 3) at times ``t`` (s)."""
        t = np.asarray(t, dtype=np.float64)
        if self.motion == "static":
            result: np.ndarray = np.broadcast_to(np.array(self.static_pose), (*t.shape, 3)).copy()
            return result
        return _rounded_rect(t * self.speed_mps, self.center, self.half, self.corner_m)

    def velocity(self, t: np.ndarray | float, eps: float = 1e-3) -> np.ndarray:
        """Planar velocity (..., 2) (central difference of the pose)."""
        a, b = self.pose(np.asarray(t) - eps), self.pose(np.asarray(t) + eps)
        result: np.ndarray = (b[..., :2] - a[..., :2]) / (2 * eps)
        return result


def _rounded_rect(s: np.ndarray, c: tuple[float, float], half: tuple[float, float], r: float) -> np.ndarray:
    """Point and heading at arc length ``s`` along a rounded rectangle, counter-clockwise,
    starting at the middle of the bottom side."""
    hx, hy = half
    r = min(r, hx, hy)
    lx, ly = 2 * (hx - r), 2 * (hy - r)
    arc = 0.5 * np.pi * r
    # pieces: half bottom, corner, right, corner, top, corner, left, corner, half bottom
    lengths = np.array([lx / 2, arc, ly, arc, lx, arc, ly, arc, lx / 2])
    total = lengths.sum()
    s = np.mod(s, total)
    ends = np.cumsum(lengths)
    k = np.searchsorted(ends, s, side="right").clip(0, len(lengths) - 1)
    u = s - (ends - lengths)[k]  # distance into the piece
    out = np.empty((*s.shape, 3))
    # straight pieces: start point and heading
    starts = {
        0: ((0.0, -hy), 0.0),
        2: ((hx, -hy + r), 0.5 * np.pi),
        4: ((hx - r, hy), np.pi),
        6: ((-hx, hy - r), 1.5 * np.pi),
        8: ((-hx + r, -hy), 0.0),
    }
    centres = {1: (hx - r, -hy + r, -0.5 * np.pi), 3: (hx - r, hy - r, 0.0),
               5: (-hx + r, hy - r, 0.5 * np.pi), 7: (-hx + r, -hy + r, np.pi)}
    for piece, ((px, py), head) in starts.items():
        m = k == piece
        out[m, 0] = px + u[m] * np.cos(head)
        out[m, 1] = py + u[m] * np.sin(head)
        out[m, 2] = head
    for piece, (qx, qy, a0) in centres.items():
        m = k == piece
        a = a0 + u[m] / max(r, 1e-9)
        out[m, 0] = qx + r * np.cos(a)
        out[m, 1] = qy + r * np.sin(a)
        out[m, 2] = a + 0.5 * np.pi
    out[..., 0] += c[0]
    out[..., 1] += c[1]
    out[..., 2] = np.mod(out[..., 2] + np.pi, 2 * np.pi) - np.pi
    return out


def robot_path_for(scenario: str, area: Area, motion: str, speed_mps: float,
                   crowd_box: tuple[float, float, float, float] | None = None) -> RobotPath:
    """The robot's route: generated scenarios place it among the crowd; ``replay`` keeps it
    in the margin around the recorded pedestrians (they cannot react to it).

    ``crowd_box`` is ``(x0, y0, x1, y1)`` of the replayed positions.
    """
    cx, cy = area.center
    if scenario == "replay" and crowd_box is not None:
        bx0, by0, bx1, by1 = crowd_box
        off = 0.5 * min(bx0 - area.x0, area.x1 - bx1, by0 - area.y0, area.y1 - by1)
        half = (0.5 * (bx1 - bx0) + off, 0.5 * (by1 - by0) + off)
        center = (0.5 * (bx0 + bx1), 0.5 * (by0 + by1))
        # beside the middle of the box's longer side, facing the crowd
        if bx1 - bx0 >= by1 - by0:
            static = (center[0], by0 - off, 0.5 * np.pi)
        else:
            static = (bx0 - off, center[1], 0.0)
        return RobotPath(motion, center, half, min(2.0, off * 2), speed_mps, static)
    hx, hy = 0.5 * (area.x1 - area.x0), 0.5 * (area.y1 - area.y0)
    half = (0.6 * hx, 0.6 * hy)
    static = (cx + 0.05 * 2 * hx, cy - 0.1 * 2 * hy, 0.5)
    return RobotPath(motion, (cx, cy), half, 2.0, speed_mps, static)
