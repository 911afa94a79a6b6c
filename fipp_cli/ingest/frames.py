"""A tf buffer over a whole recording: ``/tf``, ``/tf_static`` or ``nav_msgs/Odometry``,
with vectorised lookups at many stamps.

Edges are stored per (parent, child) as time series; a lookup composes the edges on the
path between two frames, interpolating translation linearly and rotation by slerp. A
lookup outside a dynamic edge's time span by more than the tolerance, or between frames
that are not connected, raises ``TransformError``: never a silent identity.
"""

from __future__ import annotations

import math
from collections import defaultdict, deque
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..config.ingest import IngestConfig
from ..errors import TransformError


def quat_to_matrix(q: np.ndarray) -> np.ndarray:
    """(n, 4) quaternions (x, y, z, w) -> (n, 3, 3) rotation matrices."""
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    x, y, z, w = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    return np.stack(
        [
            np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)], -1),
            np.stack([2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)], -1),
            np.stack([2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)], -1),
        ],
        -2,
    )


def slerp(q0: np.ndarray, q1: np.ndarray, w: np.ndarray) -> np.ndarray:
    """Spherical interpolation between quaternion rows at weights ``w`` (n,)."""
    dot = np.sum(q0 * q1, axis=-1)
    q1 = np.where(dot[:, None] < 0, -q1, q1)
    dot = np.abs(dot)
    theta = np.arccos(np.clip(dot, -1.0, 1.0))
    s = np.sin(theta)
    small = s < 1e-6
    with np.errstate(invalid="ignore", divide="ignore"):
        a = np.where(small, 1 - w, np.sin((1 - w) * theta) / s)
        b = np.where(small, w, np.sin(w * theta) / s)
    out = a[:, None] * q0 + b[:, None] * q1
    result: np.ndarray = out / np.linalg.norm(out, axis=-1, keepdims=True)
    return result


@dataclass
class _Edge:
    times: np.ndarray  # (m,) ns, sorted
    trans: np.ndarray  # (m, 3)
    quat: np.ndarray  # (m, 4) x y z w
    static: bool


class TfBuffer:
    """All transforms of a recording; collect with ``add``, then ``finalize`` and look up."""

    def __init__(self, tolerance_s: float = 0.5,
                 max_link_speed_mps: float = IngestConfig.max_link_speed_mps) -> None:
        self.tolerance_ns = int(tolerance_s * 1e9)
        self.max_link_speed_mps = max_link_speed_mps
        self._raw: dict[tuple[str, str], list[tuple[int, tuple[float, ...], bool]]] = defaultdict(list)
        self._edges: dict[tuple[str, str], _Edge] = {}
        self._built: dict[tuple[str, str], int] = {}  # rows of _raw[key] already in _edges[key]
        self._adj: dict[str, set[str]] = defaultdict(set)
        self._dirty = False
        self.source = "none"

    @staticmethod
    def _clean(frame: str) -> str:
        return frame.strip().lstrip("/")

    def add(self, parent: str, child: str, stamp_ns: int, t: Any, q: Any, static: bool) -> None:
        """One transform ``parent <- child`` (child's pose in parent)."""
        key = (self._clean(parent), self._clean(child))
        values = (float(t.x), float(t.y), float(t.z), float(q.x), float(q.y), float(q.z), float(q.w))
        check_transform(key[0], key[1], int(stamp_ns), values)
        self._raw[key].append((int(stamp_ns), values, static))
        self._dirty = True

    def add_tf_message(self, msg: Any, static: bool) -> None:
        """A ``tf2_msgs/TFMessage`` (``/tf`` or ``/tf_static``)."""
        for tr in msg.transforms:
            st = tr.header.stamp
            self.add(tr.header.frame_id, tr.child_frame_id, int(st.sec) * 1_000_000_000 + int(st.nanosec),
                     tr.transform.translation, tr.transform.rotation, static)
        self.source = "tf"

    def add_odometry(self, msg: Any) -> None:
        """A ``nav_msgs/Odometry``: header.frame_id <- child_frame_id at its stamp."""
        st = msg.header.stamp
        self.add(msg.header.frame_id, msg.child_frame_id, int(st.sec) * 1_000_000_000 + int(st.nanosec),
                 msg.pose.pose.position, msg.pose.pose.orientation, False)
        if self.source == "none":
            self.source = "odometry"

    def finalize(self) -> TfBuffer:
        """Sort the transforms collected so far into interpolable edges (call again after more ``add``).

        Incremental: a link whose new transforms all come at or after its last stamp is extended and
        checked from there on (ingest calls this at every batch of clouds: rebuilding every edge was
        quadratic in the recording's length, 20 s of a one-hour recording); any other link is rebuilt.
        The edges and the refusals are the same as a rebuild's."""
        if not self._dirty:
            return self
        for key, rows in self._raw.items():
            done = self._built.get(key, 0)
            if done == len(rows):
                continue
            old = self._edges.get(key)
            fresh = rows[done:]
            static = all(r[2] for r in fresh) and (old is None or old.static)
            times, arr = _sorted_rows(fresh)
            if old is None or done == 0 or static != old.static or times[0] < old.times[-1]:
                times, arr = _sorted_rows(rows)
                uniq = np.r_[True, times[1:] != times[:-1]]
                check_repeated(key[0], key[1], times, arr, uniq)
                self._edges[key] = _Edge(times[uniq], arr[uniq, :3], arr[uniq, 3:], static)
                check_motion(key[0], key[1], self._edges[key], self.max_link_speed_mps)
            else:
                self._edges[key] = _extend(key, old, times, arr, self.max_link_speed_mps)
            self._built[key] = len(rows)
            self._adj[key[0]].add(key[1])
            self._adj[key[1]].add(key[0])
        self._dirty = False
        self._check_tree()
        return self

    def _check_tree(self) -> None:
        """Refuse a tf that is not a forest: a frame with two parents, or a cycle."""
        parent_of: dict[str, str] = {}
        for parent, child in sorted(self._edges):
            if parent == child:
                raise TransformError(f"tf has a transform from frame '{child}' to itself")
            if child in parent_of and parent_of[child] != parent:
                raise TransformError(
                    f"frame '{child}' has two parents in tf ('{parent_of[child]}' and '{parent}'); "
                    "a tf tree gives each frame one parent")
            parent_of[child] = parent
        for start in parent_of:
            seen = [start]
            f = start
            while f in parent_of:
                f = parent_of[f]
                if f in seen:
                    loop = " -> ".join([*seen[seen.index(f):], f])
                    raise TransformError(f"tf has a cycle: {loop}")
                seen.append(f)

    @property
    def has_tf(self) -> bool:
        """True when the recording held any transform (tf or odometry)."""
        return bool(self._raw)

    @property
    def frames(self) -> set[str]:
        return set(self._adj)

    def roots(self) -> list[str]:
        """Frames that are never a child: the tops of the tf trees."""
        children = {c for (_, c) in self._edges}
        return sorted(f for f in self._adj if f not in children)

    def root_of(self, frame: str) -> str | None:
        """The top of the tree that holds ``frame`` (None if the buffer does not know it)."""
        frame = self._clean(frame)
        if frame not in self._adj:
            return None
        parent_of = {c: p for (p, c) in self._edges}
        seen = set()
        while frame in parent_of and frame not in seen:
            seen.add(frame)
            frame = parent_of[frame]
        return frame

    def _path(self, target: str, source: str) -> list[tuple[str, str]]:
        """Frame pairs (a, b) to walk from ``source`` to ``target``."""
        prev: dict[str, str | None] = {source: None}
        q = deque([source])
        while q:
            f = q.popleft()
            if f == target:
                break
            for n in self._adj.get(f, ()):
                if n not in prev:
                    prev[n] = f
                    q.append(n)
        if target not in prev:
            known = ", ".join(sorted(self._adj)) or "none"
            raise TransformError(
                f"no transform from frame '{source}' to '{target}' in the recording (frames with tf: {known})")
        path: list[tuple[str, str]] = []
        f = target
        parent = prev[f]
        while parent is not None:
            path.append((parent, f))
            f, parent = parent, prev[parent]
        return path[::-1]

    def _edge_at(self, key: tuple[str, str], t: np.ndarray, names: tuple[str, str]) -> tuple[np.ndarray, np.ndarray]:
        e = self._edges[key]
        n = len(t)
        if e.static or len(e.times) == 1:
            if not e.static and len(e.times) == 1:
                far = np.abs(t - e.times[0]) > self.tolerance_ns
                if far.any():
                    raise TransformError(
                        f"only one transform '{names[0]}' -> '{names[1]}' at {e.times[0] / 1e9:.3f} s; "
                        f"needed at {t[far][0] / 1e9:.3f} s"
                    )
            R = np.broadcast_to(quat_to_matrix(e.quat[-1:])[0], (n, 3, 3))
            return R, np.broadcast_to(e.trans[-1], (n, 3))
        lo, hi = e.times[0] - self.tolerance_ns, e.times[-1] + self.tolerance_ns
        bad = (t < lo) | (t > hi)
        if bad.any():
            raise TransformError(
                f"transform '{names[0]}' -> '{names[1]}' is known from {e.times[0] / 1e9:.3f} to "
                f"{e.times[-1] / 1e9:.3f} s, but is needed at {t[bad][0] / 1e9:.3f} s"
            )
        k1 = np.clip(np.searchsorted(e.times, t, side="right"), 1, len(e.times) - 1)
        k0 = k1 - 1
        span = (e.times[k1] - e.times[k0]).astype(np.float64)
        w = np.clip((t - e.times[k0]) / span, 0.0, 1.0)
        trans = e.trans[k0] + w[:, None] * (e.trans[k1] - e.trans[k0])
        quat = slerp(e.quat[k0], e.quat[k1], w)
        return quat_to_matrix(quat), trans

    def lookup(self, target: str, source: str, stamps_ns: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Rotations (n, 3, 3) and translations (n, 3) mapping ``source`` coordinates into ``target``."""
        target, source = self._clean(target), self._clean(source)
        t = np.asarray(stamps_ns, dtype=np.int64).reshape(-1)
        n = len(t)
        R = np.broadcast_to(np.eye(3), (n, 3, 3)).copy()
        p = np.zeros((n, 3))
        if target == source:
            return R, p
        # walk source -> ... -> target; each step maps a's coordinates into b's
        for a, b in self._path(target, source):
            if (b, a) in self._edges:  # b is a's parent: a's pose in b
                Re, te = self._edge_at((b, a), t, (b, a))
            else:  # a is b's parent: invert b's pose in a
                Rc, tc = self._edge_at((a, b), t, (a, b))
                Re = np.transpose(Rc, (0, 2, 1))
                te = -np.einsum("nij,nj->ni", Re, tc)
            p = np.einsum("nij,nj->ni", Re, p) + te
            R = np.einsum("nij,njk->nik", Re, R)
        return R, p

    def coverage(self, target: str, source: str) -> tuple[int, int]:
        """Time span (ns) over which every dynamic edge between the frames has data."""
        target, source = self._clean(target), self._clean(source)
        lo, hi = -(2**62), 2**62
        if target == source:
            return lo, hi
        for a, b in self._path(target, source):
            e = self._edges[(a, b) if (a, b) in self._edges else (b, a)]
            if not e.static:
                lo, hi = max(lo, int(e.times[0])), min(hi, int(e.times[-1]))
        return lo, hi

    def is_static_path(self, target: str, source: str) -> bool:
        """True when every edge between the frames is static (so the frame does not move)."""
        target, source = self._clean(target), self._clean(source)
        if target == source:
            return True
        for a, b in self._path(target, source):
            key = (a, b) if (a, b) in self._edges else (b, a)
            e = self._edges[key]
            if not (e.static or len(e.times) == 1):
                return False
        return True


#: largest accepted deviation of a tf rotation quaternion's norm from 1
QUAT_NORM_TOLERANCE = 1e-3
#: m: a tf translation farther than this (20,000 km: beyond any UTM northing, 1e7 m, or Earth-centred
#: coordinate) is damage; UTM-scale coordinates are fine (float64 keeps them to 1e-9 m)
MAX_TRANSLATION_M = 2e7


def check_transform(parent: str, child: str, stamp_ns: int, values: tuple[float, ...]) -> None:
    """Refuse a transform that is not finite or whose rotation is not a unit quaternion."""
    where = f"transform '{parent}' -> '{child}' at {stamp_ns / 1e9:.3f} s"
    if not all(math.isfinite(v) for v in values):
        raise TransformError(f"{where} holds a non-finite value ({', '.join(f'{v:g}' for v in values)})")
    if max(abs(v) for v in values[:3]) > MAX_TRANSLATION_M:
        shown = ", ".join(f"{v:g}" for v in values[:3])
        raise TransformError(f"{where} moves by more than {MAX_TRANSLATION_M:g} m ({shown}): no robot's frame "
                             "is that far")
    norm = math.sqrt(sum(v * v for v in values[3:]))
    if abs(norm - 1.0) > QUAT_NORM_TOLERANCE:
        raise TransformError(f"{where} has a rotation quaternion of norm {norm:.6g}, not a unit quaternion")


#: s: link speeds are measured over windows at least this long (tf stamps jitter by milliseconds, so
#: a centimetre of noise between two stamps 1 ms apart is no 10 m/s motion)
SPEED_WINDOW_S = 0.1
#: m and rad: a static link (``/tf_static``) republished with a value off its first by more than these has moved
STATIC_TOLERANCE_M = 0.01
STATIC_TOLERANCE_RAD = 0.01


def _turn(q: np.ndarray, q0: np.ndarray) -> np.ndarray:
    """Rotation angles (rad) between quaternion rows ``q`` and ``q0`` (either sign)."""
    a = q / np.linalg.norm(q, axis=-1, keepdims=True)
    b = q0 / np.linalg.norm(q0, axis=-1, keepdims=True)
    result: np.ndarray = 2.0 * np.arccos(np.clip(np.abs(np.sum(a * b, axis=-1)), 0.0, 1.0))
    return result


def _apart(trans: np.ndarray, quat: np.ndarray, trans0: np.ndarray,
           quat0: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(metres, radians, beyond the static tolerances) between transform rows and reference rows."""
    moved: np.ndarray = np.linalg.norm(trans - trans0, axis=1)
    turned = _turn(quat, quat0)
    return moved, turned, (moved > STATIC_TOLERANCE_M) | (turned > STATIC_TOLERANCE_RAD)


def check_repeated(parent: str, child: str, times: np.ndarray, values: np.ndarray, first: np.ndarray) -> None:
    """Refuse a link given two different values at one stamp (sorted ``times``; ``first`` marks the
    first row of each stamp, the one kept): which one holds cannot be known, and keeping the first
    silently would hide, e.g., a ``/tf_static`` republished with its old stamp and a moved sensor."""
    if first.all():
        return
    kept = np.maximum.accumulate(np.where(first, np.arange(len(times)), 0))
    rep = np.flatnonzero(~first)
    moved, turned, bad = _apart(values[rep, :3], values[rep, 3:], values[kept[rep], :3], values[kept[rep], 3:])
    if bad.any():
        k = int(np.argmax(bad))
        raise TransformError(
            f"transform '{parent}' -> '{child}' has two values at {times[rep[k]] / 1e9:.3f} s, {moved[k]:.6g} m "
            f"and {np.degrees(turned[k]):.3g} deg apart: which one holds cannot be known")


def check_motion(parent: str, child: str, edge: _Edge, max_speed_mps: float) -> None:
    """Refuse a link that teleports: a static one whose value changes, or a dynamic one that moves
    faster than ``max_speed_mps`` over any window of at least :data:`SPEED_WINDOW_S`.

    Such a jump (a map -> base_link of 50 m in one message, a sensor frame shifted by 100 m) would
    move every track placed through the link without a word."""
    n = len(edge.times)
    if n < 2:
        return
    link = f"'{parent}' -> '{child}'"
    if edge.static:
        moved, turned, bad = _apart(edge.trans, edge.quat, edge.trans[:1], edge.quat[:1])
        if bad.any():
            k = int(np.argmax(bad))
            raise TransformError(
                f"static transform {link} changes at {edge.times[k] / 1e9:.3f} s by {moved[k]:.6g} m and "
                f"{np.degrees(turned[k]):.3g} deg from its value at {edge.times[0] / 1e9:.3f} s: a static link "
                "does not move (publish a moving one on /tf)")
        return
    window_ns = int(SPEED_WINDOW_S * 1e9)
    j = np.minimum(np.searchsorted(edge.times, edge.times + window_ns, side="left"), n - 1)
    i = np.flatnonzero(j > np.arange(n))
    j = j[i]
    dist = np.linalg.norm(edge.trans[j] - edge.trans[i], axis=1)
    span = np.maximum((edge.times[j] - edge.times[i]) * 1e-9, SPEED_WINDOW_S)
    speed = dist / span
    fast = speed > max_speed_mps
    if fast.any():
        k = int(np.argmax(fast))
        a, b = int(i[k]), int(j[k])
        raise TransformError(
            f"transform {link} moves {dist[k]:.6g} m between {edge.times[a] / 1e9:.3f} and "
            f"{edge.times[b] / 1e9:.3f} s ({speed[k]:.4g} m/s), faster than ingest.max_link_speed_mps = "
            f"{max_speed_mps:g}: a teleport in the tf (raise the setting if the frame really moves that fast)")


def _sorted_rows(rows: list[tuple[int, tuple[float, ...], bool]]) -> tuple[np.ndarray, np.ndarray]:
    """Stamps and values (translation, quaternion) of transform rows, stably sorted by stamp."""
    arr = np.array([r[1] for r in rows], dtype=np.float64).reshape(-1, 7)
    times = np.array([r[0] for r in rows], dtype=np.int64)
    order = np.argsort(times, kind="stable")
    return times[order], arr[order]


def _extend(key: tuple[str, str], old: _Edge, times: np.ndarray, arr: np.ndarray, max_speed_mps: float) -> _Edge:
    """``old`` with sorted new rows none of which comes before its last stamp, checked as a rebuild
    of every row would check them: a new row at an existing stamp against the row kept there
    (:func:`check_repeated`), the motion (:func:`check_motion`) of every window that the new rows
    reach. The old rows passed these checks already, and rows before ``old.times[-1] - window``
    keep their windows."""
    last = np.r_[old.trans[-1], old.quat[-1]]
    t_all = np.r_[old.times[-1:], times]
    a_all = np.vstack([last[None, :], arr])
    uniq = np.r_[True, t_all[1:] != t_all[:-1]]
    check_repeated(key[0], key[1], t_all, a_all, uniq)
    t_new, a_new = t_all[1:][uniq[1:]], a_all[1:][uniq[1:]]
    edge = _Edge(np.r_[old.times, t_new], np.vstack([old.trans, a_new[:, :3]]),
                 np.vstack([old.quat, a_new[:, 3:]]), old.static)
    if old.static:  # every row against the first: the first and the new ones
        check_motion(key[0], key[1], _Edge(np.r_[edge.times[:1], t_new], np.vstack([edge.trans[:1], a_new[:, :3]]),
                                           np.vstack([edge.quat[:1], a_new[:, 3:]]), True), max_speed_mps)
        return edge
    i0 = int(np.searchsorted(edge.times, old.times[-1] - int(SPEED_WINDOW_S * 1e9), side="right"))
    check_motion(key[0], key[1], _Edge(edge.times[i0:], edge.trans[i0:], edge.quat[i0:], False), max_speed_mps)
    return edge


def yaw_of(R: np.ndarray) -> np.ndarray:
    """Heading (rad) of rotation matrices about the z axis."""
    result: np.ndarray = np.arctan2(R[:, 1, 0], R[:, 0, 0])
    return result
