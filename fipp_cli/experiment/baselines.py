"""Standard social-navigation baselines for the experiment: ORCA and a social-force robot.

- **ORCA** (optimal reciprocal collision avoidance, van den Berg, Guy, Lin & Manocha 2011,
  the algorithm of the RVO2 library): every neighbour ``j`` within ``neighbour_m`` gives a
  half-plane of velocities that keep the two discs apart for ``time_horizon_s`` (the velocity
  obstacle's nearest boundary point, shifted by ``responsibility`` x the needed change: 0.5 is
  the reciprocal ORCA of RVO2, 1.0 takes the whole avoidance on the robot, i.e. a VO for people
  who do not reciprocate); each wall a half-plane ``n . v <= (d - r) / wall_horizon_s``; the new
  velocity is the one closest to the preferred velocity inside every half-plane and the speed
  disc (a 2D linear program with a quadratic objective, solved exactly by enumerating its
  candidate optima, vectorised); when the half-planes of people leave nothing, the velocity that
  least violates the worst of them with the walls kept hard (RVO2's 3D LP, here over a polar
  grid of velocities).
- **Social force** (Helbing & Molnar 1995, the exponential form of ``fipp_cli/sim/crowd.py``):
  goal attraction plus repulsion from each tracked person and the walls, integrated over one
  step and capped at the robot's speed.

Both give a holonomic velocity; ``to_unicycle`` turns it into the experiment robot's
(speed, turn rate) command. Pure functions of arrays; the controllers are in ``planners.py``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from ..sim.crowd import segment_distance

F64 = NDArray[np.float64]
FALLBACK_ANGLES = 72  # the infeasible case's polar grid of velocities: angles x speeds (+ standing still)
FALLBACK_SPEEDS = 10
TOL = 1e-7  # m/s: a candidate velocity on a half-plane's boundary counts as inside


@dataclass(frozen=True)
class OrcaParams:
    """ORCA for the robot: units m, s, m/s."""

    radius_m: float = 0.6  # robot radius + pedestrian radius + margin
    time_horizon_s: float = 3.0  # people: avoid collisions within this time
    wall_horizon_s: float = 1.0  # walls: the same, shorter (walls do not move)
    neighbour_m: float = 6.0  # people farther than this are ignored
    max_neighbours: int = 10  # the nearest ones only (RVO2's maxNeighbors)
    responsibility: float = 1.0  # share of the avoidance the robot takes (0.5 = reciprocal ORCA)
    step_s: float = 0.1  # the control period (RVO2's time step: used when discs already overlap)


@dataclass(frozen=True)
class SocialForceParams:
    """The crowd's social force model (``simulate.crowd``) applied to the robot; units m, s, m/s^2."""

    relaxation_s: float = 0.5
    strength_mps2: float = 5.0  # person -> robot push (the crowd's robot_strength_mps2: symmetric)
    range_m: float = 0.3
    anisotropy: float = 0.35
    contact_stiffness_ps2: float = 50.0
    wall_strength_mps2: float = 10.0
    wall_range_m: float = 0.2
    radius_m: float = 0.55  # robot radius + body radius
    robot_radius_m: float = 0.3


def orca_halfplanes(rel_pos: F64, v_robot: F64, v_others: F64, p: OrcaParams) -> tuple[F64, F64]:
    """ORCA half-planes ``n . v <= b`` (unit ``n`` (m, 2), ``b`` (m,)) for the robot against
    neighbours at ``rel_pos`` (m, 2, their position minus the robot's) moving at ``v_others``."""
    rel_pos = np.asarray(rel_pos, np.float64).reshape(-1, 2)
    rv = np.asarray(v_robot, np.float64)[None, :] - np.asarray(v_others, np.float64).reshape(-1, 2)
    px, py = rel_pos[:, 0], rel_pos[:, 1]
    r = p.radius_m
    r2 = r * r
    dist2 = px * px + py * py
    inv_t = 1.0 / p.time_horizon_s
    # not colliding: nearest point of the truncated cone (cut-off circle or a leg)
    w = rv - inv_t * rel_pos
    wl2 = (w * w).sum(1)
    dot1 = (w * rel_pos).sum(1)
    cutoff = (dot1 < 0) & (dot1 * dot1 > r2 * wl2)
    wl = np.sqrt(np.maximum(wl2, 1e-18))
    unit_w = w / wl[:, None]
    dir_c = np.stack([unit_w[:, 1], -unit_w[:, 0]], 1)
    u_c = (r * inv_t - wl)[:, None] * unit_w
    leg = np.sqrt(np.maximum(dist2 - r2, 0.0))
    left = px * w[:, 1] - py * w[:, 0] > 0
    d2 = np.maximum(dist2, 1e-18)
    dir_left = np.stack([px * leg - py * r, px * r + py * leg], 1) / d2[:, None]
    dir_right = -np.stack([px * leg + py * r, -px * r + py * leg], 1) / d2[:, None]
    dir_leg = np.where(left[:, None], dir_left, dir_right)
    u_leg = (rv * dir_leg).sum(1)[:, None] * dir_leg - rv
    # colliding now: get out within one step
    inv_dt = 1.0 / p.step_s
    w_x = rv - inv_dt * rel_pos
    wl_x = np.sqrt(np.maximum((w_x * w_x).sum(1), 1e-18))
    unit_x = w_x / wl_x[:, None]
    dir_x = np.stack([unit_x[:, 1], -unit_x[:, 0]], 1)
    u_x = (r * inv_dt - wl_x)[:, None] * unit_x
    collide = (dist2 <= r2)[:, None]
    direction = np.where(collide, dir_x, np.where(cutoff[:, None], dir_c, dir_leg))
    u = np.where(collide, u_x, np.where(cutoff[:, None], u_c, u_leg))
    point = np.asarray(v_robot, np.float64)[None, :] + p.responsibility * u
    n = np.stack([direction[:, 1], -direction[:, 0]], 1)
    return n, (n * point).sum(1)


def wall_halfplanes(xy: F64, walls: F64, robot_radius: float, horizon_s: float) -> tuple[F64, F64]:
    """Half-planes ``n . v <= (d - r) / horizon`` keeping the robot off each wall segment
    (``walls`` (s, 2, 2)); ``n`` points from the robot to the segment's nearest point (the
    tangent line there bounds the segment, so the constraint is safe for any segment)."""
    if len(walls) == 0:
        return np.zeros((0, 2)), np.zeros(0)
    d, away = segment_distance(np.asarray(xy, np.float64).reshape(1, 2), np.asarray(walls, np.float64))
    n: F64 = -away[0]
    return n, (d[0] - robot_radius) / horizon_s


def _best_feasible(cand: F64, n: F64, b: F64, v_max: float, v_pref: F64) -> F64 | None:
    """The candidate closest to ``v_pref`` inside every half-plane and the speed disc (None: none)."""
    ok = np.hypot(cand[:, 0], cand[:, 1]) <= v_max + TOL
    if len(n):
        ok &= (cand @ n.T <= b[None, :] + TOL).all(1)
    if not ok.any():
        return None
    c = cand[ok]
    out: F64 = c[int(np.argmin(((c - v_pref) ** 2).sum(1)))]
    return out


def solve_velocity(n: F64, b: F64, v_pref: F64, v_max: float,
                   hard: NDArray[np.bool_] | None = None) -> tuple[F64, bool]:
    """The velocity closest to ``v_pref`` with ``n . v <= b`` for every row and ``|v| <= v_max``,
    and whether that set was non-empty. Exact: the optimum is ``v_pref`` (clipped), its projection
    on a line, a line-line or line-circle intersection, or the disc point in ``v_pref``'s direction;
    all are enumerated and the nearest feasible one kept. When none is feasible: the velocity of a
    polar grid that minimises the largest violation of the rows not in ``hard`` (the ``hard`` ones
    kept, as RVO2 keeps obstacles), ties to the one nearest ``v_pref``."""
    n = np.asarray(n, np.float64).reshape(-1, 2)
    b = np.asarray(b, np.float64).reshape(-1)
    v_pref = np.asarray(v_pref, np.float64)
    sp = float(np.hypot(*v_pref))
    radial = v_pref * (v_max / sp) if sp > 1e-12 else np.zeros(2)
    cands = [(v_pref if sp <= v_max else radial)[None], radial[None]]
    if len(n):
        cands.append(v_pref[None] - (n @ v_pref - b)[:, None] * n)
        h2 = v_max * v_max - b * b
        on = h2 >= 0
        foot = b[on, None] * n[on]
        t = np.stack([-n[on, 1], n[on, 0]], 1)
        h = np.sqrt(h2[on])[:, None]
        cands += [foot + h * t, foot - h * t]
        i, j = np.triu_indices(len(n), 1)
        det = n[i, 0] * n[j, 1] - n[i, 1] * n[j, 0]
        ok = np.abs(det) > 1e-9
        i, j, det = i[ok], j[ok], det[ok]
        x = (b[i] * n[j, 1] - b[j] * n[i, 1]) / det
        y = (n[i, 0] * b[j] - n[j, 0] * b[i]) / det
        cands.append(np.stack([x, y], 1))
    best = _best_feasible(np.concatenate(cands), n, b, v_max, v_pref)
    if best is not None:
        return best, True
    hard = np.zeros(len(n), bool) if hard is None else np.asarray(hard, bool)
    ang = np.linspace(-np.pi, np.pi, FALLBACK_ANGLES, endpoint=False)
    spd = np.linspace(v_max / FALLBACK_SPEEDS, v_max, FALLBACK_SPEEDS)
    grid = np.concatenate([np.zeros((1, 2)), (spd[:, None, None] * np.stack([np.cos(ang), np.sin(ang)], 1)[None])
                           .reshape(-1, 2)])
    excess = grid @ n.T - b[None, :]  # (samples, rows) > 0: violated
    soft = np.where(hard[None, :], -np.inf, excess).max(1) if (~hard).any() else np.zeros(len(grid))
    walls_ok = (excess[:, hard] <= TOL).all(1) if hard.any() else np.ones(len(grid), bool)
    if not walls_ok.any():  # even the walls conflict: minimise the worst of everything
        soft, walls_ok = excess.max(1), np.ones(len(grid), bool)
    score = np.where(walls_ok, soft, np.inf) + 1e-3 * np.hypot(*(grid - v_pref).T)
    out: F64 = grid[int(np.argmin(score))]
    return out, False


def preferred_velocity(xy: F64, goal: F64, v_max: float, a_max: float, tolerance: float) -> F64:
    """Straight to the goal at ``v_max``, slowing so it can stop there (the area has no inner walls,
    so the straight line is the shortest path)."""
    d = np.asarray(goal, np.float64) - np.asarray(xy, np.float64)
    dist = float(np.hypot(*d))
    if dist < 1e-9:
        return np.zeros(2)
    speed = min(v_max, float(np.sqrt(2.0 * a_max * max(dist - 0.5 * tolerance, 0.0))) + 0.05)
    out: F64 = d * (speed / dist)
    return out


def orca_constraints(xy: F64, v: F64, ped_xy: F64, ped_v: F64, walls: F64, robot_radius: float,
                     p: OrcaParams) -> tuple[F64, F64, NDArray[np.bool_]]:
    """The robot's half-planes ``n . v <= b`` now: the nearest ``max_neighbours`` people within
    ``neighbour_m``, then the walls (``hard`` marks the walls' rows)."""
    xy = np.asarray(xy, np.float64)
    rel = np.asarray(ped_xy, np.float64).reshape(-1, 2) - xy[None, :]
    pv = np.asarray(ped_v, np.float64).reshape(-1, 2)
    d = np.hypot(rel[:, 0], rel[:, 1])
    near = np.flatnonzero(d <= p.neighbour_m)
    near = near[np.argsort(d[near], kind="stable")[: p.max_neighbours]]
    na, ba = orca_halfplanes(rel[near], v, pv[near], p)
    nw, bw = wall_halfplanes(xy, walls, robot_radius, p.wall_horizon_s)
    hard = np.r_[np.zeros(len(na), bool), np.ones(len(nw), bool)]
    return np.concatenate([na, nw]), np.concatenate([ba, bw]), hard


def orca_velocity(xy: F64, v: F64, v_pref: F64, v_max: float, ped_xy: F64, ped_v: F64, walls: F64,
                  robot_radius: float, p: OrcaParams) -> tuple[F64, bool]:
    """The robot's ORCA velocity among the people at ``ped_xy`` (m, 2) moving at ``ped_v`` and the
    ``walls``; and whether the linear program was feasible."""
    n, b, hard = orca_constraints(xy, v, ped_xy, ped_v, walls, robot_radius, p)
    return solve_velocity(n, b, v_pref, v_max, hard)


def speed_along(heading: float, speed: float, v_max: float, n: F64, b: F64, hard: NDArray[np.bool_],
                samples: int = 21) -> float:
    """The speed along ``heading`` nearest ``speed`` whose velocity satisfies every half-plane (a
    unicycle can only move along its heading: the ORCA velocity is reached by turning, and meanwhile
    the speed keeps the constraints); when none does, the one least violating the people's rows
    with the walls' kept if possible."""
    if len(n) == 0:
        return speed
    s = np.linspace(0.0, v_max, samples)
    s = np.unique(np.r_[s, min(max(speed, 0.0), v_max)])
    vel = s[:, None] * np.array([np.cos(heading), np.sin(heading)])[None, :]
    excess = vel @ n.T - b[None, :]
    ok = (excess <= TOL).all(1)
    if ok.any():
        return float(s[ok][int(np.argmin(np.abs(s[ok] - speed)))])
    walls_ok = (excess[:, hard] <= TOL).all(1) if hard.any() else np.ones(len(s), bool)
    soft = excess[:, ~hard].max(1) if (~hard).any() else excess.max(1)
    if not walls_ok.any():
        walls_ok, soft = np.ones(len(s), bool), excess.max(1)
    return float(s[int(np.argmin(np.where(walls_ok, soft, np.inf) + 1e-3 * np.abs(s - speed)))])


def social_force_accel(xy: F64, v: F64, goal: F64, v0: float, ped_xy: F64, walls: F64,
                       p: SocialForceParams) -> F64:
    """The social force on the robot (m/s^2): toward the goal at ``v0``, pushed by every person
    (exponential, stronger for people ahead) and every wall, as in ``SocialForceCrowd``."""
    xy = np.asarray(xy, np.float64)
    e = np.asarray(goal, np.float64) - xy
    e = e / max(float(np.hypot(*e)), 1e-9)
    acc: F64 = (v0 * e - np.asarray(v, np.float64)) / p.relaxation_s
    diff = xy[None, :] - np.asarray(ped_xy, np.float64).reshape(-1, 2)
    if len(diff):
        d = np.hypot(diff[:, 0], diff[:, 1])
        nrm = diff / np.maximum(d, 1e-9)[:, None]
        cos_phi = -(nrm @ e)
        w = p.anisotropy + (1 - p.anisotropy) * 0.5 * (1 + cos_phi)
        mag = p.strength_mps2 * np.exp((p.radius_m - d) / p.range_m) * w
        mag += p.contact_stiffness_ps2 * np.maximum(p.radius_m - d, 0.0)
        acc = acc + (mag[:, None] * nrm).sum(0)
    if len(walls):
        dw, nw = segment_distance(xy[None, :], np.asarray(walls, np.float64))
        magw = p.wall_strength_mps2 * np.exp((p.robot_radius_m - dw[0]) / p.wall_range_m)
        magw += p.contact_stiffness_ps2 * np.maximum(p.robot_radius_m - dw[0], 0.0)
        acc = acc + (magw[:, None] * nw[0]).sum(0)
    return acc


def social_force_velocity(xy: F64, v: F64, goal: F64, v_pref_speed: float, v_max: float, a_max: float,
                          dt: float, ped_xy: F64, walls: F64, p: SocialForceParams) -> F64:
    """The velocity after one step ``dt`` of the social force, the change within ``a_max * dt``
    and the speed within ``v_max`` (the robot's limits)."""
    v = np.asarray(v, np.float64)
    dv = dt * social_force_accel(xy, v, goal, v_pref_speed, ped_xy, walls, p)
    m = float(np.hypot(*dv))
    if m > a_max * dt:
        dv *= a_max * dt / m
    out: F64 = v + dv
    s = float(np.hypot(*out))
    return out * (v_max / s) if s > v_max else out


def to_unicycle(v_des: F64, yaw: float, v_max: float, yaw_rate_max: float, gain: float = 2.5) -> tuple[float, float]:
    """(speed, turn rate) for a unicycle heading ``yaw`` that wants the velocity ``v_des``: turn
    toward it (proportional, within ``yaw_rate_max``) and go at its speed scaled by the cosine of
    the heading error (0 beyond 90 degrees: never backwards)."""
    s = float(np.hypot(*v_des))
    if s < 1e-6:
        return 0.0, 0.0
    err = float(np.mod(np.arctan2(v_des[1], v_des[0]) - yaw + np.pi, 2 * np.pi) - np.pi)
    w = float(np.clip(gain * err, -yaw_rate_max, yaw_rate_max))
    return float(min(s, v_max) * max(0.0, np.cos(err))), w
