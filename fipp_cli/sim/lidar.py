"""A spinning multi-ring LiDAR raycast with open3d against ground, walls and people.

Geometry: the ground is a quad, the walls are vertical quads, static clutter (``clutter.py``,
optional) is one merged mesh of its own label, and every person is a capsule mesh (1.7 m
tall, 0.25 m radius by default) placed at their position each frame.
Occlusion comes out of the raycasting only.

Speed (``cast``): a static sensor casts against the static world once (one
``open3d.t.geometry.RaycastingScene``, hits cached for that pose) and then, per frame,
only the firing columns whose azimuth can meet a body against a small scene holding all
people as one merged mesh (vertices moved with numpy); a ray's return is the nearer hit.
A moving sensor builds one scene per frame from the static meshes plus the merged people
and casts once. ``cast_naive`` (one scene per frame, one mesh per person) is the
baseline ``benchmarks/bench_simulate.py`` compares against and the tests check the fast
path with (same hits).

Sensor effects (VLP-16 like): Gaussian range noise along the ray, range quantisation,
random dropouts, a minimum and maximum range, and an intensity from a per-surface
reflectivity times the cosine of the incidence angle (0..100, like calibrated VLP-16
reflectivity of diffuse surfaces). Points are ordered azimuth-major (one column of all
rings after another), like the Velodyne driver's output.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import open3d as o3d

from ..config.simulate import LidarConfig
from .scenarios import Area

LABEL_GROUND, LABEL_WALL, LABEL_PERSON, LABEL_CLUTTER = 0, 1, 2, 3
REFLECTIVITY = {LABEL_GROUND: 12.0, LABEL_WALL: 40.0, LABEL_CLUTTER: 25.0}


@dataclass(frozen=True)
class BodyTemplate:
    """A closed triangle mesh of one person standing at the origin (feet at z = 0)."""

    vertices: np.ndarray  # float32 (V, 3)
    triangles: np.ndarray  # uint32 (T, 3)
    radius: float
    height: float


def capsule(radius: float, height: float, segments: int = 12, cap_rings: int = 3) -> BodyTemplate:
    """A capsule ``height`` tall (feet to top of head) with ``radius``: a cylinder with
    hemispherical ends, ``segments`` facets around."""
    rings_z, rings_r = [], []
    # bottom cap (south pole excluded), cylinder, top cap (north pole excluded)
    for k in range(1, cap_rings + 1):
        a = -0.5 * np.pi + 0.5 * np.pi * k / cap_rings
        rings_z.append(radius + radius * np.sin(a))
        rings_r.append(radius * np.cos(a))
    for k in range(cap_rings - 1, 0, -1):
        a = 0.5 * np.pi - 0.5 * np.pi * k / cap_rings
        rings_z.append(height - radius + radius * np.sin(a))
        rings_r.append(radius * np.cos(a))
    rings_z.insert(cap_rings, height - radius)
    rings_r.insert(cap_rings, radius)
    az = 2 * np.pi * np.arange(segments) / segments
    ring_v = [np.stack([r * np.cos(az), r * np.sin(az), np.full(segments, z)], -1)
              for z, r in zip(rings_z, rings_r, strict=True)]
    verts = np.concatenate([*ring_v, np.array([[0, 0, 0.0], [0, 0, height]])])
    south, north = len(verts) - 2, len(verts) - 1
    tris = []
    j = np.arange(segments)
    jn = (j + 1) % segments
    nr = len(rings_z)
    for k in range(nr - 1):
        lower, upper = k * segments + j, (k + 1) * segments + j
        lower_next, upper_next = k * segments + jn, (k + 1) * segments + jn
        tris += [np.stack([lower, lower_next, upper_next], -1), np.stack([lower, upper_next, upper], -1)]
    tris.append(np.stack([np.full(segments, south), jn, j], -1))
    top = (nr - 1) * segments
    tris.append(np.stack([np.full(segments, north), top + j, top + jn], -1))
    return BodyTemplate(verts.astype(np.float32), np.concatenate(tris).astype(np.uint32), radius, height)


def world_meshes(
    area: Area, wall_height: float, ground_margin: float = 2.0
) -> dict[int, tuple[np.ndarray, np.ndarray]]:
    """Ground quad (label 0) and the four walls as vertical quads (label 1)."""
    g = ground_margin
    gv = np.array(
        [
            [area.x0 - g, area.y0 - g, 0],
            [area.x1 + g, area.y0 - g, 0],
            [area.x1 + g, area.y1 + g, 0],
            [area.x0 - g, area.y1 + g, 0],
        ],
        np.float32,
    )
    gt = np.array([[0, 1, 2], [0, 2, 3]], np.uint32)
    wv, wt = [], []
    for k, (a, b) in enumerate(area.walls()):
        base = 4 * k
        wv += [[a[0], a[1], 0], [b[0], b[1], 0], [b[0], b[1], wall_height], [a[0], a[1], wall_height]]
        wt += [[base, base + 1, base + 2], [base, base + 2, base + 3]]
    return {LABEL_GROUND: (gv, gt), LABEL_WALL: (np.array(wv, np.float32), np.array(wt, np.uint32))}


def people_mesh(body: BodyTemplate, xy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """One merged mesh of a body at each of ``xy`` (n, 2)."""
    n = len(xy)
    off = np.zeros((n, 1, 3), np.float32)
    off[:, 0, :2] = xy
    v = (body.vertices[None] + off).reshape(-1, 3)
    t = (body.triangles[None] + (len(body.vertices) * np.arange(n, dtype=np.uint32))[:, None, None]).reshape(-1, 3)
    return np.ascontiguousarray(v), np.ascontiguousarray(t)


@dataclass
class Hits:
    """Raw ray hits: distance (inf = no hit), what was hit, and the incidence cosine."""

    t: np.ndarray  # float32 (R,)
    label: np.ndarray  # int8 (R,) -1 none
    person: np.ndarray  # int32 (R,) index into the people of the frame, -1 if not a person
    cos_inc: np.ndarray  # float32 (R,)


def _tensor(array: np.ndarray) -> Any:
    """An open3d tensor sharing ``array``'s data (its stubs omit the default dtype and device)."""
    return o3d.core.Tensor(array)  # type: ignore[call-overload]


def _rays(origin: np.ndarray, dirs: np.ndarray) -> Any:
    r = np.empty((len(dirs), 6), np.float32)
    r[:, :3] = origin
    r[:, 3:] = dirs
    return _tensor(r)


def _unpack(ans: dict[str, Any], dirs: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    t = ans["t_hit"].numpy()
    gid = ans["geometry_ids"].numpy().astype(np.int64)
    pid = ans["primitive_ids"].numpy().astype(np.int64)
    nrm = ans["primitive_normals"].numpy()
    cos = np.abs((nrm * dirs).sum(-1)).astype(np.float32)
    return t, gid, pid, cos


class World:
    """Static geometry in one raycasting scene, with hits cached per sensor pose."""

    def __init__(self, area: Area, wall_height: float,
                 clutter: tuple[np.ndarray, np.ndarray] | None = None) -> None:
        self.area = area
        self.wall_height = wall_height
        self.meshes = world_meshes(area, wall_height)
        if clutter is not None and len(clutter[1]):  # static objects (``clutter.py``), raycast like the walls
            self.meshes[LABEL_CLUTTER] = clutter
        self.scene = o3d.t.geometry.RaycastingScene()
        self.label_of_geometry: dict[int, int] = {}
        for label, (v, t) in self.meshes.items():
            gid = self.scene.add_triangles(_tensor(v), _tensor(t))
            self.label_of_geometry[gid] = label
        self._cache_key: tuple[float, ...] | None = None
        self._last_key: tuple[float, ...] | None = None
        self._cache: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None

    def use_cache(self, key: tuple[float, ...]) -> bool:
        """Whether to take the static hits for sensor pose ``key`` from the cache: yes once
        the same pose came twice in a row (a static sensor). Records ``key`` as the last pose."""
        if self._cache is not None and self._cache_key == key:
            return True
        repeated = self._last_key == key
        self._last_key = key
        return repeated

    def cast(
        self, origin: np.ndarray, dirs: np.ndarray, key: tuple[float, ...]
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Distance, label (-1 none) and incidence cosine of every ray against the static world."""
        if self._cache is not None and self._cache_key == key:
            return self._cache
        t, gid, _, cos = _unpack(self.scene.cast_rays(_rays(origin, dirs)), dirs)
        label = np.full(len(t), -1, np.int8)
        for g, lab in self.label_of_geometry.items():
            label[gid == g] = lab
        self._cache_key, self._cache = key, (t, label, cos)
        return t, label, cos


def columns_near(origin: np.ndarray, col_dirs: np.ndarray, people_xy: np.ndarray, radius: float) -> np.ndarray:
    """Mask of the firing columns whose azimuth can meet one of the bodies.

    ``col_dirs`` (C, 3) are the columns' directions, evenly spaced over the full circle
    in increasing azimuth (as ``Lidar`` makes them). Each body covers a conservative
    angular interval (radius widened by 5 %, plus one column), marked with a difference
    array: O(people + columns).
    """
    C = len(col_dirs)
    dx = people_xy[:, 0] - origin[0]
    dy = people_xy[:, 1] - origin[1]
    dist = np.hypot(dx, dy)
    phi = np.arctan2(dy, dx)
    r = radius * 1.05
    half = np.where(dist > r, np.arcsin(np.minimum(1.0, r / np.maximum(dist, 1e-9))), np.pi)
    step = 2 * np.pi / C
    az0 = float(np.arctan2(col_dirs[0, 1], col_dirs[0, 0]))
    lo = np.floor((phi - half - az0) / step).astype(np.int64) - 1
    hi = np.ceil((phi + half - az0) / step).astype(np.int64) + 1
    length = np.minimum(hi - lo + 1, C)
    start = np.mod(lo, C)
    end = start + length
    diff = np.zeros(C + 1, np.int64)
    wrap = end > C
    np.add.at(diff, start, 1)
    np.add.at(diff, np.where(wrap, C, end), -1)
    np.add.at(diff, np.zeros(int(wrap.sum()), np.int64), 1)
    np.add.at(diff, end[wrap] - C, -1)
    return np.cumsum(diff[:C]) > 0


def cast(
    world: World,
    body: BodyTemplate,
    origin: np.ndarray,
    dirs: np.ndarray,
    people_xy: np.ndarray,
    key: tuple[float, ...],
    rings: int = 1,
) -> Hits:
    """Fast path. A static sensor: cached static hits plus a per-frame scene of all people
    merged into one mesh; a moving one: one per-frame scene of static meshes and people.

    ``dirs`` are azimuth-major with ``rings`` rays per firing column; only the columns
    whose azimuth can meet a body are cast against the people (exact: a ray outside a
    body's angular interval cannot hit it).
    """
    if not world.use_cache(key):
        return _cast_combined(world, body, origin, dirs, people_xy)
    t, label, cos = world.cast(origin, dirs, key)
    t = t.copy()
    label = label.copy()
    cos = cos.copy()
    person = np.full(len(t), -1, np.int32)
    if len(people_xy):
        cols = columns_near(origin, dirs[::rings], people_xy, body.radius)
        idx = (np.flatnonzero(cols)[:, None] * rings + np.arange(rings)[None, :]).reshape(-1)
        if len(idx):
            scene = o3d.t.geometry.RaycastingScene()
            v, tri = people_mesh(body, people_xy)
            scene.add_triangles(_tensor(v), _tensor(tri))
            sub = dirs[idx]
            tp, _, pid, cp = _unpack(scene.cast_rays(_rays(origin, sub)), sub)
            nearer = tp < t[idx]
            j = idx[nearer]
            t[j] = tp[nearer]
            label[j] = LABEL_PERSON
            cos[j] = cp[nearer]
            person[j] = (pid[nearer] // len(body.triangles)).astype(np.int32)
    return Hits(t, label, person, cos)


def _cast_combined(
    world: World, body: BodyTemplate, origin: np.ndarray, dirs: np.ndarray, people_xy: np.ndarray
) -> Hits:
    """A sensor that moved: one scene of the static meshes plus all people merged, one cast."""
    scene = o3d.t.geometry.RaycastingScene()
    label_of: dict[int, int] = {}
    for label, (verts, tris) in world.meshes.items():
        label_of[scene.add_triangles(_tensor(verts), _tensor(tris))] = label
    people_gid = -2
    if len(people_xy):
        v, tri = people_mesh(body, people_xy)
        people_gid = scene.add_triangles(_tensor(v), _tensor(tri))
    t, gid, pid, cos = _unpack(scene.cast_rays(_rays(origin, dirs)), dirs)
    labels = np.full(len(t), -1, np.int8)
    for g, lab in label_of.items():
        labels[gid == g] = lab
    person = np.full(len(t), -1, np.int32)
    isp = gid == people_gid
    labels[isp] = LABEL_PERSON
    person[isp] = (pid[isp] // len(body.triangles)).astype(np.int32)
    return Hits(t, labels, person, cos)


def cast_naive(world: World, body: BodyTemplate, origin: np.ndarray, dirs: np.ndarray, people_xy: np.ndarray) -> Hits:
    """Baseline: a new scene per frame holding ground, walls and one mesh per person."""
    scene = o3d.t.geometry.RaycastingScene()
    label_of: dict[int, tuple[int, int]] = {}
    for label, (verts, tris) in world.meshes.items():
        label_of[scene.add_triangles(_tensor(verts), _tensor(tris))] = (label, -1)
    for i, xy in enumerate(people_xy):
        v = body.vertices + np.array([xy[0], xy[1], 0.0], np.float32)
        label_of[scene.add_triangles(_tensor(v), _tensor(body.triangles))] = (LABEL_PERSON, i)
    t, gid, _, cos = _unpack(scene.cast_rays(_rays(origin, dirs)), dirs)
    labels = np.full(len(t), -1, np.int8)
    person = np.full(len(t), -1, np.int32)
    for g, (lab, i) in label_of.items():
        m = gid == g
        labels[m] = lab
        person[m] = i
    return Hits(t, labels, person, cos)


class Lidar:
    """Beam pattern and sensor effects of a spinning LiDAR."""

    def __init__(self, cfg: LidarConfig) -> None:
        self.cfg = cfg
        self.elevations_deg = np.linspace(cfg.min_elevation_deg, cfg.max_elevation_deg, cfg.rings)
        n_az = int(round(360.0 / cfg.azimuth_step_deg))
        self.azimuths_deg = np.arange(n_az) * (360.0 / n_az)
        el = np.deg2rad(self.elevations_deg)
        az = np.deg2rad(self.azimuths_deg)
        A, E = np.meshgrid(az, el, indexing="ij")  # azimuth-major
        self.ring = np.broadcast_to(np.arange(cfg.rings), A.shape).reshape(-1).astype(np.uint16)
        self.dirs = (
            np.stack([np.cos(E) * np.cos(A), np.cos(E) * np.sin(A), np.sin(E)], -1).reshape(-1, 3).astype(np.float32)
        )

    @property
    def n_rays(self) -> int:
        """Rays per revolution (rings x columns)."""
        return len(self.dirs)

    def world_dirs(self, yaw: float) -> np.ndarray:
        """Beam directions rotated by the sensor's yaw into map axes."""
        c, s = np.cos(yaw), np.sin(yaw)
        d = self.dirs
        out = np.empty_like(d)
        out[:, 0] = c * d[:, 0] - s * d[:, 1]
        out[:, 1] = s * d[:, 0] + c * d[:, 1]
        out[:, 2] = d[:, 2]
        return out

    def measure(self, hits: Hits, rng: np.random.Generator, person_reflectivity: np.ndarray) -> Scan:
        """Turn raw hits into noisy returns in the sensor frame (random draws only for
        the rays that hit something within range)."""
        c = self.cfg
        cand = np.flatnonzero(np.isfinite(hits.t) & (hits.t >= c.min_range_m) & (hits.t <= c.max_range_m))
        keep = cand[rng.random(len(cand)) >= c.dropout]
        m = len(keep)
        r = hits.t[keep] + rng.normal(0.0, c.range_noise_m, m).astype(np.float32)
        if c.range_resolution_m > 0:
            r = np.round(r / c.range_resolution_m) * c.range_resolution_m
        r = np.maximum(r, 0.0).astype(np.float32)
        pts = self.dirs[keep] * r[:, None]
        label = hits.label[keep]
        person = hits.person[keep]
        refl = np.where(label == LABEL_GROUND, REFLECTIVITY[LABEL_GROUND], REFLECTIVITY[LABEL_WALL]).astype(np.float32)
        refl[label == LABEL_CLUTTER] = REFLECTIVITY[LABEL_CLUTTER]
        isp = person >= 0
        if isp.any():
            refl[isp] = person_reflectivity[person[isp]]
        inten = refl * hits.cos_inc[keep] + rng.normal(0.0, 1.0, m).astype(np.float32)
        inten = np.clip(np.round(inten), 0, 100).astype(np.float32) + np.float32(0.0)
        return Scan(pts.astype(np.float32), inten, label, person, self.ring[keep])


@dataclass
class Scan:
    """Returns of one revolution in the sensor frame."""

    points: np.ndarray  # float32 (k, 3)
    intensity: np.ndarray  # float32 (k,)
    label: np.ndarray  # int8 (k,)
    person: np.ndarray  # int32 (k,) index into the frame's people, -1 otherwise
    ring: np.ndarray  # uint16 (k,)

    def hits_per_person(self, n: int) -> np.ndarray:
        """Number of returns on each of the frame's ``n`` people."""
        p = self.person[self.person >= 0]
        return np.bincount(p, minlength=n)[:n] if n else np.zeros(0, np.int64)


def person_reflectivity(ids: np.ndarray) -> np.ndarray:
    """A stable clothing reflectivity per person id (10..60), the same in every frame."""
    h = (np.asarray(ids, dtype=np.uint64) * np.uint64(2654435761)) % np.uint64(51)
    result: np.ndarray = (10.0 + h.astype(np.float32)).astype(np.float32)
    return result
