"""Static clutter of person size: poles, bins, tables, bushes and parked bicycles.

A naive people detector takes such objects for people (a bin or a bush is as tall and as
wide as a body; a table's top is at hip height; a bicycle is split into person-sized parts).
They are placed reproducibly from the seed (their own random stream), inside the area but
clear of the walls at the flows' ends, of each other (``min_gap_m``) and of the robot's stand
and route; the generated crowd walks around them (``crowd.py``: each object is a circle of
its footprint). Every object is a closed triangle mesh; all of them are merged into one
static mesh that ``lidar.World`` raycasts like the walls (label ``LABEL_CLUTTER``). They are
never in the ground truth.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..config.simulate import ClutterConfig
from .scenarios import Area, RobotPath

#: distance kept from the walls at the flows' ends (where pedestrians enter and leave) and the sides (m)
END_CLEARANCE_M = 2.5
SIDE_CLEARANCE_M = 1.0


@dataclass(frozen=True)
class ClutterObject:
    """One object: its kind, where it stands (map, m), its heading, the radius of the circle
    around its footprint (what the crowd keeps clear of), its height and its shape parameters."""

    kind: str
    x: float
    y: float
    yaw: float
    radius: float
    height: float
    size: tuple[float, ...]  # kind-specific dimensions (see ``_shape``)
    seed: int  # the shape's own irregularity (bushes)


def _dims(kind: str, rng: np.random.Generator) -> tuple[float, float, tuple[float, ...]]:
    """Footprint radius, height and the shape parameters of one object of ``kind``."""
    u = rng.random(4)
    if kind == "pole":  # lamp posts, sign posts, bollards of person height
        r, h = 0.04 + 0.08 * u[0], 1.2 + 1.8 * u[1]
        return r, h, (r,)
    if kind == "bin":
        r, h = 0.2 + 0.15 * u[0], 0.9 + 0.35 * u[1]
        return r, h, (r,)
    if kind == "table":  # four legs and a top, from coffee-table to bar-table height
        lx, ly, h = 0.6 + 0.6 * u[0], 0.6 + 0.3 * u[1], 0.7 + 0.4 * u[2]
        return 0.5 * float(np.hypot(lx, ly)), h, (lx, ly)
    if kind == "bush":  # an irregular blob standing on the ground
        r, h = 0.3 + 0.3 * u[0], 0.9 + 0.8 * u[1]
        return r * 1.25, h, (r,)
    if kind == "bicycle":  # parked: two wheels, a frame, a saddle, handlebars at ~1 m
        s = 0.9 + 0.2 * u[0]
        return 0.9 * s, 1.0 * s, (s,)
    raise ValueError(f"unknown clutter kind {kind!r}")


def _route_points(robot: RobotPath) -> np.ndarray:
    """The robot's stand and its route (the loop a moving robot drives), as points every ~0.2 m."""
    pts = [np.asarray(robot.static_pose[:2], dtype=np.float64)[None]]
    loop = RobotPath("moving", robot.center, robot.half, robot.corner_m, 1.0, robot.static_pose)
    length = 4.0 * (robot.half[0] + robot.half[1])
    pts.append(loop.pose(np.arange(0.0, length, 0.2))[:, :2])
    return np.concatenate(pts)


def place_clutter(cfg: ClutterConfig, area: Area, robot: RobotPath, rng: np.random.Generator,
                  attempts: int = 200) -> list[ClutterObject]:
    """``cfg.count`` objects (kinds round robin) by rejection sampling; an object that finds no
    free place in ``attempts`` draws is left out (a crowded small area holds fewer)."""
    route = _route_points(robot)
    placed: list[ClutterObject] = []
    x0, x1 = area.x0 + END_CLEARANCE_M, area.x1 - END_CLEARANCE_M
    y0, y1 = area.y0 + SIDE_CLEARANCE_M, area.y1 - SIDE_CLEARANCE_M
    for i in range(cfg.count):
        kind = cfg.kinds[i % len(cfg.kinds)]
        radius, height, size = _dims(kind, rng)
        yaw = float(rng.uniform(-np.pi, np.pi))
        seed = int(rng.integers(0, 2**31 - 1))
        cand = np.c_[rng.uniform(x0 + radius, x1 - radius, attempts), rng.uniform(y0 + radius, y1 - radius, attempts)]
        ok = np.sqrt(((cand[:, None] - route[None]) ** 2).sum(-1)).min(1) >= radius + cfg.min_gap_m
        if placed:
            others = np.array([[o.x, o.y, o.radius] for o in placed])
            gap = np.sqrt(((cand[:, None] - others[None, :, :2]) ** 2).sum(-1)) - others[None, :, 2] - radius
            ok &= gap.min(1) >= cfg.min_gap_m
        good = np.flatnonzero(ok)
        if len(good) == 0:
            continue
        x, y = cand[good[0]]
        placed.append(ClutterObject(kind, float(x), float(y), yaw, float(radius), float(height), size, seed))
    return placed


def obstacle_circles(objects: list[ClutterObject]) -> np.ndarray:
    """(k, 3) x, y, radius of each object's footprint circle (what the crowd walks around)."""
    return np.array([[o.x, o.y, o.radius] for o in objects], dtype=np.float64).reshape(-1, 3)


# -- meshes ---------------------------------------------------------------------------

Mesh = tuple[np.ndarray, np.ndarray]  # vertices (V, 3) float64, triangles (T, 3) int64


def _box(centre: np.ndarray, axes: np.ndarray, half: np.ndarray) -> Mesh:
    """A closed box: ``axes`` (3, 3) rows are its unit axes, ``half`` its half sizes."""
    s = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)], dtype=np.float64)
    v = centre + (s * half) @ axes
    t = np.array([[0, 1, 3], [0, 3, 2], [4, 6, 7], [4, 7, 5], [0, 4, 5], [0, 5, 1],
                  [2, 3, 7], [2, 7, 6], [0, 2, 6], [0, 6, 4], [1, 5, 7], [1, 7, 3]], dtype=np.int64)
    return v, t


def _tube(p0: np.ndarray, p1: np.ndarray, width: float) -> Mesh:
    """A square bar of ``width`` from ``p0`` to ``p1`` (a frame tube, a table leg, a rim segment)."""
    d = p1 - p0
    length = float(np.linalg.norm(d))
    a = d / max(length, 1e-9)
    ref = np.array([0.0, 0.0, 1.0]) if abs(a[2]) < 0.9 else np.array([1.0, 0.0, 0.0])
    b = np.cross(a, ref)
    b /= np.linalg.norm(b)
    c = np.cross(a, b)
    return _box(0.5 * (p0 + p1), np.stack([a, b, c]), np.array([0.5 * length, 0.5 * width, 0.5 * width]))


def _cylinder(r: float, z0: float, z1: float, segments: int = 16) -> Mesh:
    """A closed vertical cylinder on the origin."""
    az = 2 * np.pi * np.arange(segments) / segments
    ring = np.c_[r * np.cos(az), r * np.sin(az)]
    v = np.concatenate([np.c_[ring, np.full(segments, z0)], np.c_[ring, np.full(segments, z1)],
                        [[0, 0, z0], [0, 0, z1]]])
    j = np.arange(segments)
    jn = (j + 1) % segments
    bottom, top = 2 * segments, 2 * segments + 1
    t = np.concatenate([np.c_[j, jn, jn + segments], np.c_[j, jn + segments, j + segments],
                        np.c_[np.full(segments, bottom), jn, j], np.c_[np.full(segments, top), j + segments,
                                                                       jn + segments]])
    return v, t.astype(np.int64)


def _blob(r: float, height: float, seed: int, rings: int = 7, segments: int = 14) -> Mesh:
    """An irregular closed blob (a bush): a sphere of radius ``r`` with its radius perturbed by
    up to 30 % per vertex, stretched to ``height`` and standing on the ground."""
    rng = np.random.default_rng(seed)
    pol = np.pi * np.arange(1, rings) / rings
    az = 2 * np.pi * np.arange(segments) / segments
    P, A = np.meshgrid(pol, az, indexing="ij")
    rad = r * (1.0 + 0.3 * (rng.random(P.shape) - 0.5) * 2)
    v = np.stack([rad * np.sin(P) * np.cos(A), rad * np.sin(P) * np.sin(A), -np.cos(P)], -1).reshape(-1, 3)
    v = np.concatenate([v, [[0, 0, -1.0], [0, 0, 1.0]]])
    v[:, 2] = (v[:, 2] + 1.0) * 0.5 * height  # -1..1 -> 0..height
    tris = []
    j = np.arange(segments)
    jn = (j + 1) % segments
    for k in range(rings - 2):
        lo, hi = k * segments, (k + 1) * segments
        tris += [np.c_[lo + j, lo + jn, hi + jn], np.c_[lo + j, hi + jn, hi + j]]
    south, north = len(v) - 2, len(v) - 1
    last = (rings - 2) * segments
    tris += [np.c_[np.full(segments, south), jn, j], np.c_[np.full(segments, north), last + j, last + jn]]
    return v, np.concatenate(tris).astype(np.int64)


def _merge(parts: list[Mesh]) -> Mesh:
    vs, ts, off = [], [], 0
    for v, t in parts:
        vs.append(v)
        ts.append(t + off)
        off += len(v)
    return np.concatenate(vs), np.concatenate(ts)


def _wheel(cx: float, cz: float, r: float, width: float, segments: int = 14) -> list[Mesh]:
    """A rim of ``segments`` bars in the bike's x-z plane, plus two crossed spokes."""
    a = 2 * np.pi * np.arange(segments + 1) / segments
    pts = np.c_[cx + r * np.cos(a), np.zeros(segments + 1), cz + r * np.sin(a)]
    parts = [_tube(pts[i], pts[i + 1], width) for i in range(segments)]
    parts += [_tube(np.array([cx - r, 0, cz]), np.array([cx + r, 0, cz]), 0.01),
              _tube(np.array([cx, 0, cz - r]), np.array([cx, 0, cz + r]), 0.01)]
    return parts


def _shape(o: ClutterObject) -> Mesh:
    """The object's mesh in its own frame (origin on the ground at its centre, x along its yaw)."""
    if o.kind in ("pole", "bin"):
        return _cylinder(o.size[0], 0.0, o.height)
    if o.kind == "bush":
        return _blob(o.size[0], o.height, o.seed)
    if o.kind == "table":
        lx, ly = o.size
        top = _box(np.array([0.0, 0.0, o.height - 0.02]), np.eye(3), np.array([0.5 * lx, 0.5 * ly, 0.02]))
        legs = [_tube(np.array([sx * (0.5 * lx - 0.05), sy * (0.5 * ly - 0.05), 0.0]),
                      np.array([sx * (0.5 * lx - 0.05), sy * (0.5 * ly - 0.05), o.height - 0.04]), 0.05)
                for sx in (-1, 1) for sy in (-1, 1)]
        return _merge([top, *legs])
    if o.kind == "bicycle":
        s = o.size[0]
        r = 0.34 * s

        def p(x: float, y: float, z: float) -> np.ndarray:
            return np.array([x, y, z]) * s

        rear, front, bb = p(-0.52, 0, 0.34), p(0.52, 0, 0.34), p(0.0, 0, 0.3)
        seat_top, head_top, head_low = p(-0.12, 0, 0.82), p(0.42, 0, 0.85), p(0.46, 0, 0.65)
        bar = p(0.44, 0, 1.0)
        parts = [*_wheel(rear[0], rear[2], r, 0.035), *_wheel(front[0], front[2], r, 0.035),
                 _tube(bb, seat_top, 0.035), _tube(bb, head_low, 0.04), _tube(seat_top, head_top, 0.035),
                 _tube(bb, rear, 0.025), _tube(seat_top, rear, 0.02), _tube(head_low, front, 0.03),
                 _tube(head_low, bar, 0.035), _tube(bar + p(0, -0.3, 0), bar + p(0, 0.3, 0), 0.03),
                 _box(seat_top + p(-0.02, 0, 0.06), np.eye(3), p(0.13, 0.07, 0.03))]
        return _merge(parts)
    raise ValueError(f"unknown clutter kind {o.kind!r}")


def object_mesh(o: ClutterObject) -> Mesh:
    """The object's mesh placed in map."""
    v, t = _shape(o)
    c, s = np.cos(o.yaw), np.sin(o.yaw)
    out = v.copy()
    out[:, 0] = o.x + c * v[:, 0] - s * v[:, 1]
    out[:, 1] = o.y + s * v[:, 0] + c * v[:, 1]
    return out, t


def clutter_mesh(objects: list[ClutterObject]) -> tuple[np.ndarray, np.ndarray]:
    """All objects merged into one mesh (float32 vertices, uint32 triangles, open3d's types)."""
    v, t = _merge([object_mesh(o) for o in objects])
    return np.ascontiguousarray(v, dtype=np.float32), np.ascontiguousarray(t, dtype=np.uint32)
