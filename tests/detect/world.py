"""A small, independent test world for the detector (deliberately NOT fipp's simulator).

People are plain vertical cylinders (radius 0.2-0.3 m, height 1.5-1.95 m) walking at
0.5-1.8 m/s in a walled room with a few pillars and one bin (both static cylinders). A
VLP-16 (16 rings, -15..+15 deg, 0.2 deg azimuth, 10 Hz) stands at 0.6-1.2 m on a robot
that is static or drives and turns. The ground is a plane, flat or gently sloped. The
sensor may be tilted by a few degrees and that tilt is NOT in the pose handed to the
detector (a mis-calibrated mount): the reported points are the sensor-frame hits put in
the fixed frame with (x, y, z, yaw) only, so the ground looks tilted. 2 cm Gaussian
range noise, 3 % dropouts.

Ray casting is analytic and vectorised with numpy: ray-plane for ground and walls,
ray-cylinder (side and top cap) for people, pillars and the bin, restricted per object
to the azimuth columns that can meet it.

Ground truth per scan: every person hit by at least ``truth_min_hits`` rays (before
dropouts), i.e. not fully occluded, within ``truth_range_m`` of the sensor.

A 2D-laser world (``leg_world``) has people as two leg cylinders (radius 0.05-0.08 m)
swinging with their gait, seen by a 2D scanner at 0.3 m height.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import pandas as pd

from fipp_cli.detect import CloudScan, LaserScan2D


@dataclass(frozen=True)
class WorldSpec:
    people: int = 25
    seconds: float = 10.0
    rate_hz: float = 10.0
    room: float = 30.0  # square room side (m), centred on the origin
    sensor_height: float = 0.9
    tilt_deg: tuple[float, float] = (0.0, 0.0)  # roll, pitch (not in the reported pose)
    slope: tuple[float, float] = (0.0, 0.0)  # ground z = a x + b y
    motion: str = "static"  # "static" | "moving"
    robot_speed: float = 1.0
    pillars: tuple[tuple[float, float, float], ...] = ((4.0, 3.0, 0.25), (-5.0, -4.0, 0.3), (6.0, -6.0, 0.2))
    bin_xy: tuple[float, float] = (-3.0, 4.0)
    bin_radius: float = 0.25
    bin_height: float = 1.0
    azimuth_deg: float = 0.2
    range_noise: float = 0.02
    dropout: float = 0.03
    truth_min_hits: int = 1
    truth_range_m: float = 25.0
    seed: int = 0


@dataclass
class World:
    spec: WorldSpec
    times: np.ndarray
    people_xy: np.ndarray  # (T, P, 2)
    radius: np.ndarray  # (P,)
    height: np.ndarray  # (P,)
    sensor: np.ndarray  # (T, 4) x, y, z, yaw (reported pose)
    truth: pd.DataFrame = field(default_factory=pd.DataFrame)


def _walk(rng: np.random.Generator, n: int, steps: int, dt: float, half: float, radius: np.ndarray,
          obstacles: np.ndarray) -> np.ndarray:
    """People walking with slowly turning headings, kept apart from each other, the walls
    and the static obstacles by a simple repulsion (vectorised over pairs)."""
    pos = np.zeros((n, 2))
    placed = 0
    while placed < n:  # rejection sampling of non-overlapping starts
        cand = rng.uniform(-half + 1.5, half - 1.5, 2)
        d_obs = np.hypot(*(obstacles[:, :2] - cand).T) - obstacles[:, 2] if len(obstacles) else np.array([9.0])
        d_sensor = np.hypot(*(cand - np.array([0.0, 0.0])))
        if (placed and np.min(np.hypot(*(pos[:placed] - cand).T)) < 1.0) or d_obs.min() < 0.8 or d_sensor < 1.5:
            continue
        pos[placed] = cand
        placed += 1
    speed = rng.uniform(0.5, 1.8, n)
    heading = rng.uniform(-np.pi, np.pi, n)
    out = np.empty((steps, n, 2))
    for k in range(steps):
        out[k] = pos
        heading += rng.normal(0, 0.15, n)
        v = speed[:, None] * np.c_[np.cos(heading), np.sin(heading)]
        d = pos[:, None, :] - pos[None, :, :]
        dist = np.hypot(d[..., 0], d[..., 1]) + np.eye(n) * 1e9
        gap = dist - radius[:, None] - radius[None, :]
        push = np.where(gap < 0.6, (0.6 - gap) * 4.0, 0.0)
        v += (push[..., None] * d / dist[..., None]).sum(1)
        for ox, oy, orad in obstacles:
            dd = pos - np.array([ox, oy])
            dn = np.hypot(dd[:, 0], dd[:, 1])
            g = dn - orad - radius
            v += np.where(g < 0.8, (0.8 - g) * 4.0, 0.0)[:, None] * dd / dn[:, None]
        # walls: turn back
        for ax in range(2):
            hi = pos[:, ax] > half - 1.2
            lo = pos[:, ax] < -half + 1.2
            v[hi, ax] = -np.abs(v[hi, ax]) - 0.3
            v[lo, ax] = np.abs(v[lo, ax]) + 0.3
        sp = np.hypot(v[:, 0], v[:, 1])
        v *= (np.minimum(sp, 1.1 * speed) / np.maximum(sp, 1e-9))[:, None]
        heading = np.arctan2(v[:, 1], v[:, 0])
        pos = pos + v * dt
    return out


def _rot(roll: float, pitch: float, yaw: float) -> np.ndarray:
    cr, sr, cp, sp, cy, sy = np.cos(roll), np.sin(roll), np.cos(pitch), np.sin(pitch), np.cos(yaw), np.sin(yaw)
    rz = np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]])
    ry = np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
    rx = np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]])
    return rz @ ry @ rx


def _cast_cylinders(o: np.ndarray, d: np.ndarray, col_az: np.ndarray, best: np.ndarray, label: np.ndarray,
                    cyl: np.ndarray, ground_z: np.ndarray, first_label: int) -> None:
    """Update ``best`` range and ``label`` (in place) with hits on vertical cylinders.

    ``d`` is (R, C, 3) ray directions (rings x columns), ``col_az`` the world azimuth of
    each column's horizontal direction; ``cyl`` rows are (x, y, radius, height)."""
    n_cols = d.shape[1]
    step = 2 * np.pi / n_cols
    for j, (cx, cy, r, h) in enumerate(cyl):
        dx, dy = cx - o[0], cy - o[1]
        dist = np.hypot(dx, dy)
        if dist <= r + 0.05:
            continue
        half = np.arcsin(min(1.0, r / dist)) + np.deg2rad(3.0)
        a0 = np.arctan2(dy, dx)
        cols = (np.arange(int(np.floor((a0 - half - col_az[0]) / step)),
                          int(np.ceil((a0 + half - col_az[0]) / step)) + 1)) % n_cols
        dd = d[:, cols, :]
        ox, oy = o[0] - cx, o[1] - cy
        a = dd[..., 0] ** 2 + dd[..., 1] ** 2
        b = 2 * (ox * dd[..., 0] + oy * dd[..., 1])
        c = ox * ox + oy * oy - r * r
        disc = b * b - 4 * a * c
        ok = disc >= 0
        sq = np.sqrt(np.where(ok, disc, 0.0))
        s1 = (-b - sq) / (2 * a)
        s2 = (-b + sq) / (2 * a)
        z0 = ground_z[j]
        top = z0 + h
        z1 = o[2] + s1 * dd[..., 2]
        hit_side = ok & (s1 > 0) & (z1 >= z0) & (z1 <= top)
        s = np.where(hit_side, s1, np.inf)
        # top cap: a descending ray entering the cylinder above its top
        with np.errstate(divide="ignore", invalid="ignore"):
            s_top = (top - o[2]) / dd[..., 2]
        cap = ok & ~hit_side & (dd[..., 2] < 0) & (s_top >= s1) & (s_top <= s2) & (s_top > 0)
        s = np.where(cap, s_top, s)
        sub_best = best[:, cols]
        better = s < sub_best
        best[:, cols] = np.where(better, s, sub_best)
        label[:, cols] = np.where(better, first_label + j, label[:, cols])


def make_world(spec: WorldSpec) -> World:
    rng = np.random.default_rng(spec.seed)
    steps = int(round(spec.seconds * spec.rate_hz))
    dt = 1.0 / spec.rate_hz
    times = 100.0 + np.arange(steps) * dt
    radius = rng.uniform(0.2, 0.3, spec.people)
    height = rng.uniform(1.5, 1.95, spec.people)
    obstacles = np.array([*spec.pillars, (*spec.bin_xy, spec.bin_radius)], dtype=float).reshape(-1, 3)
    half = spec.room / 2
    xy = _walk(rng, spec.people, steps, dt, half, radius, obstacles)
    sensor = np.zeros((steps, 4))
    if spec.motion == "moving":
        # a weaving loop around the room's centre, clear of the pillars, the bin and the walls
        rad0 = min(10.5, half - 3.5)
        ang = np.zeros(steps)
        for k in range(1, steps):
            rad = rad0 + 1.0 * np.sin(0.5 * times[k - 1])
            ang[k] = ang[k - 1] + spec.robot_speed * dt / rad
        rad = rad0 + 1.0 * np.sin(0.5 * times)
        sensor[:, 0] = rad * np.cos(ang)
        sensor[:, 1] = rad * np.sin(ang)
        vx = np.gradient(sensor[:, 0], dt) if steps > 1 else np.zeros(steps)
        vy = np.gradient(sensor[:, 1], dt) if steps > 1 else np.ones(steps)
        sensor[:, 3] = np.arctan2(vy, vx)
    a, b = spec.slope
    sensor[:, 2] = a * sensor[:, 0] + b * sensor[:, 1] + spec.sensor_height
    return World(spec, times, xy, radius, height, sensor)


def _rays(spec: WorldSpec, pose: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    elev = np.deg2rad(np.linspace(-15.0, 15.0, 16))
    n_cols = int(round(360.0 / spec.azimuth_deg))
    az = -np.pi + 2 * np.pi * np.arange(n_cols) / n_cols
    E, A = np.meshgrid(elev, az, indexing="ij")
    d_s = np.stack([np.cos(E) * np.cos(A), np.cos(E) * np.sin(A), np.sin(E)], -1)  # (16, C, 3)
    R = _rot(np.deg2rad(spec.tilt_deg[0]), np.deg2rad(spec.tilt_deg[1]), pose[3])
    d_w = d_s @ R.T
    col_az = az + pose[3]
    return d_s, d_w, col_az


def cast(world: World, k: int, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """Points (n, 3) of scan ``k`` in the fixed frame (as reported) and per-person hits."""
    spec = world.spec
    pose = world.sensor[k]
    o = pose[:3]
    d_s, d, col_az = _rays(spec, pose)
    best = np.full(d.shape[:2], np.inf)
    label = np.full(d.shape[:2], -1, dtype=np.int64)
    a, b = spec.slope
    with np.errstate(divide="ignore", invalid="ignore"):
        s_g = (a * o[0] + b * o[1] - o[2]) / (d[..., 2] - a * d[..., 0] - b * d[..., 1])
    s_g = np.where(s_g > 0, s_g, np.inf)
    best = np.minimum(best, s_g)
    label[np.isfinite(s_g)] = 0
    half = spec.room / 2
    for ax in range(2):
        for wall in (-half, half):
            with np.errstate(divide="ignore", invalid="ignore"):
                s_w = (wall - o[ax]) / d[..., ax]
            s_w = np.where(s_w > 0, s_w, np.inf)
            better = s_w < best
            best = np.where(better, s_w, best)
            label[better] = 1
    statics = np.array([*spec.pillars, (*spec.bin_xy, spec.bin_radius)], dtype=float).reshape(-1, 3)
    heights = np.r_[np.full(len(spec.pillars), 3.0), spec.bin_height]
    s_cyl = np.c_[statics, heights]
    gz = a * s_cyl[:, 0] + b * s_cyl[:, 1]
    _cast_cylinders(o, d, col_az, best, label, s_cyl, gz, 2)
    people = np.c_[world.people_xy[k], world.radius, world.height]
    gz = a * people[:, 0] + b * people[:, 1]
    first = 2 + len(s_cyl)
    _cast_cylinders(o, d, col_az, best, label, people, gz, first)
    hits = np.bincount((label[label >= first] - first).ravel(), minlength=len(people))
    rng_m = best + rng.normal(0, spec.range_noise, best.shape)
    keep = np.isfinite(best) & (best < 100.0) & (rng.random(best.shape) >= spec.dropout)
    # sensor-frame points, then reported with (x, y, z, yaw) only (tilt unknown)
    p_s = d_s[keep] * rng_m[keep][:, None]
    cy, sy = np.cos(pose[3]), np.sin(pose[3])
    p = np.c_[cy * p_s[:, 0] - sy * p_s[:, 1] + o[0], sy * p_s[:, 0] + cy * p_s[:, 1] + o[1], p_s[:, 2] + o[2]]
    return p.astype(np.float32), hits


def clouds(world: World, seed: int = 1) -> tuple[list[CloudScan], pd.DataFrame]:
    """All scans (as a list; tests are small) and the ground truth table ``t, id, x, y``."""
    rng = np.random.default_rng(seed)
    scans, rows = [], []
    spec = world.spec
    for k, t in enumerate(world.times):
        pts, hits = cast(world, k, rng)
        pose = world.sensor[k]
        scans.append(CloudScan(t=float(t), points=pts, sensor_pose=tuple(float(v) for v in pose)))
        rng_p = np.hypot(*(world.people_xy[k] - pose[:2]).T)
        vis = (hits >= spec.truth_min_hits) & (rng_p <= spec.truth_range_m)
        idx = np.flatnonzero(vis)
        rows.append(pd.DataFrame({"t": t, "id": idx, "x": world.people_xy[k, idx, 0], "y": world.people_xy[k, idx, 1],
                                  "hits": hits[idx]}))
    return scans, pd.concat(rows, ignore_index=True)


def cloud_stream(world: World, seed: int = 1):
    """A callable returning a fresh iterator over the scans (re-casts; memory flat)."""

    def gen():
        rng = np.random.default_rng(seed)
        for k, t in enumerate(world.times):
            pts, _ = cast(world, k, rng)
            yield CloudScan(t=float(t), points=pts, sensor_pose=tuple(float(v) for v in world.sensor[k]))

    return gen


def truth_of(world: World, seed: int = 1) -> pd.DataFrame:
    rng = np.random.default_rng(seed)
    spec = world.spec
    rows = []
    for k, t in enumerate(world.times):
        _, hits = cast(world, k, rng)
        pose = world.sensor[k]
        rng_p = np.hypot(*(world.people_xy[k] - pose[:2]).T)
        idx = np.flatnonzero((hits >= spec.truth_min_hits) & (rng_p <= spec.truth_range_m))
        rows.append(pd.DataFrame({"t": t, "id": idx, "x": world.people_xy[k, idx, 0], "y": world.people_xy[k, idx, 1],
                                  "hits": hits[idx]}))
    return pd.concat(rows, ignore_index=True)


# --------------------------------------------------------------------------- 2D laser


@dataclass(frozen=True)
class LegSpec:
    people: int = 15
    seconds: float = 10.0
    rate_hz: float = 15.0
    room: float = 20.0
    fov_deg: float = 360.0
    resolution_deg: float = 0.25
    laser_height: float = 0.3
    range_noise: float = 0.01
    dropout: float = 0.03
    motion: str = "static"
    pillars: tuple[tuple[float, float, float], ...] = ((3.0, 2.0, 0.1), (-3.0, -2.5, 0.15), (2.5, -3.5, 0.08))
    seed: int = 0


def leg_world(spec: LegSpec) -> tuple[list[LaserScan2D], pd.DataFrame]:
    """People as two legs (radius 0.05-0.08 m, stance 0.15-0.3 m apart across the heading,
    swinging up to +-0.2 m along it with the gait, more when faster), a 2D laser at the origin (or driving)."""
    rng = np.random.default_rng(spec.seed)
    steps = int(round(spec.seconds * spec.rate_hz))
    dt = 1.0 / spec.rate_hz
    radius = rng.uniform(0.2, 0.3, spec.people)
    obstacles = np.array(spec.pillars, dtype=float).reshape(-1, 3)
    xy = _walk(rng, spec.people, steps, dt, spec.room / 2, radius, obstacles)
    leg_r = rng.uniform(0.05, 0.08, spec.people)
    stance = rng.uniform(0.15, 0.3, spec.people)
    phase0 = rng.uniform(0, 2 * np.pi, spec.people)
    n_beams = int(round(spec.fov_deg / spec.resolution_deg))
    inc = np.deg2rad(spec.resolution_deg)
    angle_min = -np.deg2rad(spec.fov_deg) / 2
    scans, rows = [], []
    half = spec.room / 2
    for k in range(steps):
        t = 50.0 + k * dt
        if spec.motion == "moving":
            pose = np.array([-5.0 + 0.8 * k * dt, -5.0 + 0.5 * k * dt, 0.0, 0.5 + 0.2 * np.sin(0.4 * k * dt)])
        else:
            pose = np.array([0.0, 0.0, 0.0, 0.0])
        v = xy[min(k + 1, steps - 1)] - xy[max(k - 1, 0)]
        hd = np.arctan2(v[:, 1], v[:, 0])
        speed = np.hypot(v[:, 0], v[:, 1]) / (2 * dt)
        phase = phase0 + 2 * np.pi * 0.9 * k * dt * (speed > 0.1)
        along = (0.1 + 0.1 * np.minimum(speed, 1.8) / 1.8) * np.sin(phase)  # shin height: <= 0.4 m apart along
        fwd = np.c_[np.cos(hd), np.sin(hd)]
        side = np.c_[-np.sin(hd), np.cos(hd)]
        legs = np.concatenate([xy[k] + side * stance[:, None] / 2 + fwd * along[:, None],
                               xy[k] - side * stance[:, None] / 2 - fwd * along[:, None]])
        cyl = np.r_[np.c_[obstacles, np.full(len(obstacles), 2.0)],
                    np.c_[legs, np.r_[leg_r, leg_r], np.full(len(legs), 1.0)]]
        ang = angle_min + inc * np.arange(n_beams) + pose[3]
        d = np.stack([np.cos(ang), np.sin(ang), np.zeros_like(ang)], -1)[None]  # (1, B, 3)
        o = np.array([pose[0], pose[1], spec.laser_height])
        best = np.full((1, n_beams), np.inf)
        for ax in range(2):
            for wall in (-half, half):
                with np.errstate(divide="ignore", invalid="ignore"):
                    s_w = (wall - o[ax]) / d[..., ax]
                best = np.minimum(best, np.where(s_w > 0, s_w, np.inf))
        label = np.full((1, n_beams), -1, dtype=np.int64)
        # full circle of columns: reuse the cylinder caster (col_az = beam angles)
        _cast_cylinders_2d(o, d[0], best[0], label[0], cyl)
        first = len(obstacles)
        lab = label[0]
        person_hit = lab >= first
        hits = np.bincount((lab[person_hit] - first) % spec.people, minlength=spec.people)
        r = best[0] + rng.normal(0, spec.range_noise, n_beams)
        r[rng.random(n_beams) < spec.dropout] = np.nan
        r[~np.isfinite(best[0])] = np.inf
        scans.append(LaserScan2D(t=t, angle_min=float(angle_min), angle_increment=float(inc),
                                 ranges=r.astype(np.float32), range_min=0.05, range_max=30.0,
                                 sensor_pose=(float(pose[0]), float(pose[1]), float(pose[3]))))
        idx = np.flatnonzero(hits >= 1)
        rows.append(pd.DataFrame({"t": t, "id": idx, "x": xy[k, idx, 0], "y": xy[k, idx, 1], "hits": hits[idx]}))
    return scans, pd.concat(rows, ignore_index=True)


def _cast_cylinders_2d(o: np.ndarray, d: np.ndarray, best: np.ndarray, label: np.ndarray, cyl: np.ndarray) -> None:
    """Horizontal rays (B, 3) against circles; vectorised over rays x cylinders."""
    ox = o[0] - cyl[:, 0]
    oy = o[1] - cyl[:, 1]
    r = cyl[:, 2]
    b = 2 * (ox[None] * d[:, 0:1] + oy[None] * d[:, 1:2])  # (B, K)
    c = (ox * ox + oy * oy - r * r)[None]
    disc = b * b - 4 * c
    ok = disc >= 0
    s1 = (-b - np.sqrt(np.where(ok, disc, 0))) / 2
    s = np.where(ok & (s1 > 0), s1, np.inf)
    j = np.argmin(s, axis=1)
    sj = s[np.arange(len(s)), j]
    better = sj < best
    best[better] = sj[better]
    label[better] = j[better]
