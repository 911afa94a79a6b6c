"""People from leg tracks (``laser.people_from: leg_tracks``): track each leg, pair leg tracks that move together.

The per-scan pairing (``laser._people``, ``people_from: scan_pairs``) decides in every scan anew which legs
belong together, so a person whose legs are seen together in one scan and one at a time in the next jumps
between a midpoint (score: the legs' mean) and a leg (score halved). Here, as leg_tracker does:

1. **Leg tracks.** Every leg detection (``DetectionTable.legs``, centres moved ``leg_centre_offset_m`` away
   from the sensor) is tracked with the filter of ``track.py`` (constant velocity, GNN, RTS smoothing) under
   ``LEG_TRACKING``: a leg stands still in stance and swings at up to ~3 m/s within a quarter of a stride,
   so its white-acceleration noise is 15 m/s^2 (a person's: 3), its measurements are tighter (0.05 m: a
   leg's centroid, not a person's), its gate is capped at 0.5 m, two hits confirm it, it coasts 0.5 s.
   Between two of its detections a leg track has a position at every scan (linear interpolation of the
   smoothed states): the leg hidden behind the other is where it was predicted to be.
2. **Pairs.** Two leg tracks are one person when, over the scans where both are alive (at least
   ``MIN_COMMON_SCANS``), they lie within ``pair_max_m`` of each other in at least ``MIN_CLOSE_SHARE`` of
   them and their mean velocities there differ by at most ``MAX_VELOCITY_DIFF_MPS``. Candidate pairs are
   taken greedily, most scans close first; a leg track pairs with one other at a time (a later partner
   only outside the scans of the first: a leg whose track broke pairs again). Pairs sharing a leg track
   are one person (connected components).
3. **People.** At each scan where one of its legs is seen, a person is the mean of its legs alive there:
   the midpoint when both are seen, the seen leg and the other's interpolated position when one is hidden
   (so a hidden leg moves the person by nothing but the interpolation error); score: the seen legs' mean.
   A leg track that never pairs is a person only if it moves (bounding box diagonal at least
   ``UNPAIRED_MIN_TRAVEL_M``) and its detections' mean score is at least ``UNPAIRED_MIN_SCORE``.
4. The per-scan pairs' person detections (``DetectionTable.table``) farther than ``pair_max_m`` from every
   leg-track person of their scan are kept as they are (legs whose tracks never confirmed or paired: at
   7.5 Hz leg tracks break often). All go through the people tracker as ``scan_pairs``'s do
   (``track.track``, the ``laser.track_min_score`` floor with a model, ``track.fill_gaps``): the same
   track table at the scans.

Vectorised over legs, tracks and scans (pandas joins and group-bys); one Python loop over the candidate
pairs of leg tracks (few: pairs of tracks ever alive in the same scan).
"""

from __future__ import annotations

import numpy as np
import pandas as pd
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components

from ..config.detect import DEFAULT_CONFIG, DetectConfig, LaserDetectConfig, TrackingConfig
from ..errors import BadInputError
from .track import _forward, _smooth, fill_gaps, track
from .types import DetectionTable, concat_detections, detections_frame

#: the leg filter (see the module docstring, step 1): legs accelerate ~5x harder than people, are measured
#: ~3x tighter, never jump more than 0.5 m between scans (7.5-15 Hz), and are not re-linked or dropped as
#: static here (a standing person's legs stand still; pairing and the people tracker decide)
LEG_TRACKING = TrackingConfig(accel_sigma_mps2=15.0, meas_sigma_m=0.05, init_speed_sigma_mps=1.5, gate_max_m=0.5,
                              confirm_hits=2, tentative_max_gap_s=0.3, max_coast_s=0.5, min_travel_m=0.0,
                              relink_max_gap_s=0.0)
#: scans both leg tracks must be alive in to be compared
MIN_COMMON_SCANS = 4
#: share of the common scans in which the two legs lie within ``pair_max_m``
MIN_CLOSE_SHARE = 0.7
#: m/s: their mean velocities over the common scans differ by at most this (a stride averages out)
MAX_VELOCITY_DIFF_MPS = 0.5
#: an unpaired leg track is a person only if its detections' mean score is at least this (rules score every
#: leg 1; the packaged model's legs of walking people score 0.73-0.92, quartiles, on positive_7)
UNPAIRED_MIN_SCORE = 0.7


def leg_detections(t: float, sensor_xy: tuple[float, float], x: np.ndarray, y: np.ndarray, width: np.ndarray,
                   n_points: np.ndarray, score: np.ndarray, cfg: LaserDetectConfig) -> pd.DataFrame:
    """One scan's legs as detection rows (``is_person`` True: each is a leg), centres moved
    ``leg_centre_offset_m`` away from the sensor as the per-scan pairing moves them."""
    dx, dy = x - sensor_xy[0], y - sensor_xy[1]
    rr = np.maximum(np.hypot(dx, dy), 1e-6)
    return detections_frame(t, x + cfg.leg_centre_offset_m * dx / rr, y + cfg.leg_centre_offset_m * dy / rr,
                            n_points, width, np.full(len(x), np.nan), score, np.ones(len(x), bool))


def leg_tracks(legs: pd.DataFrame, scan_times: np.ndarray) -> pd.DataFrame:
    """Leg tracks at every scan of their life: ``uid, f`` (index into the sorted unique ``scan_times``),
    ``t, x, y, vx, vy`` (smoothed; interpolated at scans where the leg went unseen), ``seen``, ``score``
    (the leg's, 0 when unseen), ``n_points``."""
    cols = {"uid": "int64", "f": "int64", "t": "float64", "x": "float64", "y": "float64", "vx": "float64",
            "vy": "float64", "seen": "bool", "score": "float64", "n_points": "int64"}
    empty = pd.DataFrame({k: pd.Series([], dtype=v) for k, v in cols.items()})
    ok = np.isfinite(legs[["t", "x", "y"]].to_numpy(np.float64)).all(axis=1) & legs["is_person"].to_numpy(bool)
    det = legs.loc[ok, ["t", "x", "y", "score", "n_points"]].sort_values("t", kind="stable").reset_index(drop=True)
    if len(det) == 0:
        return empty
    hist, conf = _forward(det, LEG_TRACKING)
    keep = np.isin(hist["uid"], conf)
    hist = _smooth({k: v[keep] for k, v in hist.items()}, LEG_TRACKING.smooth)
    seen = hist["det"] >= 0
    if not seen.any():
        return empty
    scans = np.unique(np.asarray(scan_times, np.float64))
    di = hist["det"][seen].astype(np.int64)
    rows = pd.DataFrame({"uid": hist["uid"][seen], "t": hist["t"][seen], "x": hist["xs"][seen, 0],
                         "y": hist["xs"][seen, 1], "vx": hist["xs"][seen, 2], "vy": hist["xs"][seen, 3],
                         "score": det["score"].to_numpy()[di], "n_points": det["n_points"].to_numpy()[di]})
    rows["f"] = np.clip(np.searchsorted(scans, rows["t"].to_numpy() - 1e-9), 0, len(scans) - 1)
    rows = rows.sort_values(["uid", "f"], kind="stable").drop_duplicates(["uid", "f"]).reset_index(drop=True)
    # every scan between each track's first and last detection (vectorised over tracks)
    uid = rows["uid"].to_numpy()
    f = rows["f"].to_numpy()
    first = np.r_[True, uid[1:] != uid[:-1]]
    last = np.r_[uid[1:] != uid[:-1], True]
    f0, f1, u = f[first], f[last], uid[first]
    span = f1 - f0 + 1
    du = np.repeat(u, span)
    df = np.repeat(f0, span) + (np.arange(span.sum()) - np.repeat(np.cumsum(span) - span, span))
    m = len(scans) + 1
    key = uid * m + f
    dkey = du * m + df
    j = np.searchsorted(key, dkey, side="right") - 1  # the detection at or before (same track: df >= its first)
    k = np.minimum(j + 1, len(key) - 1)
    k = np.where(uid[k] == du, k, j)
    tj, tk, td = rows["t"].to_numpy()[j], rows["t"].to_numpy()[k], scans[df]
    w = np.where(tk > tj, (td - tj) / np.where(tk > tj, tk - tj, 1.0), 0.0)
    exact = key[j] == dkey
    w[exact] = 0.0
    out = {"uid": du, "f": df, "t": td}
    for c in ("x", "y", "vx", "vy"):
        v = rows[c].to_numpy()
        out[c] = v[j] + w * (v[k] - v[j])
    out["seen"] = exact
    out["score"] = np.where(exact, rows["score"].to_numpy()[j], 0.0)
    out["n_points"] = np.where(exact, rows["n_points"].to_numpy()[j], 0)
    return pd.DataFrame(out).astype(cols)


def pair_leg_tracks(dense: pd.DataFrame, pair_max_m: float) -> dict[int, int]:
    """Leg track uid -> person group (the smallest uid of its connected pairs); unpaired tracks are absent."""
    if len(dense) == 0:
        return {}
    a = dense[["uid", "f", "x", "y", "vx", "vy"]]
    j = a.merge(a, on="f", suffixes=("_a", "_b"))
    j = j[j["uid_a"].to_numpy() < j["uid_b"].to_numpy()]
    if len(j) == 0:
        return {}
    j = j.assign(close=np.hypot(j["x_a"] - j["x_b"], j["y_a"] - j["y_b"]) <= pair_max_m)
    g = j.groupby(["uid_a", "uid_b"], sort=False).agg(
        common=("f", "size"), close=("close", "sum"), f0=("f", "min"), f1=("f", "max"), vxa=("vx_a", "mean"),
        vya=("vy_a", "mean"), vxb=("vx_b", "mean"), vyb=("vy_b", "mean")).reset_index()
    ok = (g["common"] >= MIN_COMMON_SCANS) & (g["close"] >= MIN_CLOSE_SHARE * g["common"]) \
        & (np.hypot(g["vxa"] - g["vxb"], g["vya"] - g["vyb"]) <= MAX_VELOCITY_DIFF_MPS)
    g = g[ok].sort_values(["close", "common"], ascending=False, kind="stable")
    if len(g) == 0:
        return {}
    taken: dict[int, list[tuple[int, int]]] = {}
    edges: list[tuple[int, int]] = []
    for ua, ub, f0, f1 in zip(g["uid_a"].to_numpy(), g["uid_b"].to_numpy(), g["f0"].to_numpy(), g["f1"].to_numpy(),
                              strict=True):  # greedy over candidate pairs of leg tracks (few)
        busy = taken.get(int(ua), []) + taken.get(int(ub), [])
        if any(s <= f1 and f0 <= e for s, e in busy):
            continue
        for u in (int(ua), int(ub)):
            taken.setdefault(u, []).append((int(f0), int(f1)))
        edges.append((int(ua), int(ub)))
    nodes = np.unique(np.array(edges, np.int64))
    idx = np.searchsorted(nodes, np.array(edges, np.int64))
    graph = coo_matrix((np.ones(len(edges)), (idx[:, 0], idx[:, 1])), shape=(len(nodes), len(nodes)))
    _, comp = connected_components(graph, directed=False)
    root = pd.Series(nodes).groupby(comp).transform("min").to_numpy()
    return {int(n): int(r) for n, r in zip(nodes, root, strict=True)}


def people_detections(dense: pd.DataFrame, groups: dict[int, int], cfg: DetectConfig = DEFAULT_CONFIG) -> pd.DataFrame:
    """Person detections (``DETECTION_COLUMNS``) of paired leg tracks that move and of the unpaired ones that
    move and score high (module docstring, step 3)."""
    if len(dense) == 0:
        return concat_detections([])
    travel, single_w = cfg.tracking.min_travel_m, cfg.laser.single_leg_weight
    gid = dense["uid"].map(groups).fillna(-1).to_numpy(np.int64)
    parts = []
    paired = dense[gid >= 0].assign(g=gid[gid >= 0])
    if len(paired):
        p = paired.assign(ss=paired["score"].where(paired["seen"])).groupby(["g", "f"], sort=False).agg(
            t=("t", "first"), x=("x", "mean"), y=("y", "mean"), xmin=("x", "min"), xmax=("x", "max"),
            ymin=("y", "min"), ymax=("y", "max"), seen=("seen", "any"), alive=("seen", "size"), score=("ss", "mean"),
            n=("n_points", "sum")).reset_index()
        both = p[p["alive"].to_numpy() >= 2].groupby("g")
        spread = np.hypot(both["x"].max() - both["x"].min(), both["y"].max() - both["y"].min())
        moving = spread.index[spread.to_numpy() >= travel]  # a pair of chair legs stands still
        p = p[p["seen"].to_numpy() & p["g"].isin(moving).to_numpy()]
        lone = p["alive"].to_numpy() < 2  # outside its pair's common scans a leg is a single leg
        parts.append(pd.DataFrame({"t": p["t"], "x": p["x"], "y": p["y"], "n_points": p["n"],
                                   "size": np.hypot(p["xmax"] - p["xmin"], p["ymax"] - p["ymin"]),
                                   "height": np.nan, "score": p["score"] * np.where(lone, single_w, 1.0),
                                   "is_person": True}))
    single = dense[(gid < 0) & dense["seen"].to_numpy()]
    if len(single):
        s = single.groupby("uid")
        spread = np.hypot(s["x"].max() - s["x"].min(), s["y"].max() - s["y"].min())
        good = spread.index[(spread.to_numpy() >= travel) & (s["score"].mean().to_numpy() >= UNPAIRED_MIN_SCORE)]
        single = single[single["uid"].isin(good)]
        parts.append(pd.DataFrame({"t": single["t"], "x": single["x"], "y": single["y"],
                                   "n_points": single["n_points"], "size": 0.0, "height": np.nan,
                                   "score": single["score"] * single_w, "is_person": True}))
    return concat_detections(parts).sort_values("t", kind="stable").reset_index(drop=True)


def track_leg_people(detections: DetectionTable, cfg: DetectConfig = DEFAULT_CONFIG) -> pd.DataFrame:
    """People tracks from leg tracks (``people_from: leg_tracks``): the track table ``t, frame, id, x, y, vx,
    vy`` at the scan stamps, as ``track_scans`` gives for ``scan_pairs``."""
    if detections.legs is None:
        raise BadInputError("people_from leg_tracks needs the leg detections of detect_scans (DetectionTable.legs)")
    dense = leg_tracks(detections.legs, detections.scan_times)
    people = people_detections(dense, pair_leg_tracks(dense, cfg.laser.pair_max_m), cfg)
    people = concat_detections([people, _unexplained(detections.people(), people, cfg.laser.pair_max_m)])
    floor = cfg.laser.track_min_score if detections.model else None
    return fill_gaps(track(people, cfg, floor), detections.scan_times, cfg.laser.fill_gaps_s)


def _unexplained(scan_people: pd.DataFrame, from_tracks: pd.DataFrame, radius_m: float) -> pd.DataFrame:
    """The per-scan pairs' person detections with no leg-track person within ``radius_m`` in the same scan:
    legs whose tracks never confirmed or paired stay people as ``scan_pairs`` makes them."""
    if len(scan_people) == 0 or len(from_tracks) == 0:
        return scan_people
    a = scan_people.reset_index(drop=True).reset_index()
    j = a[["index", "t", "x", "y"]].merge(from_tracks[["t", "x", "y"]], on="t", suffixes=("", "_p"))
    near = j["index"][np.hypot(j["x"] - j["x_p"], j["y"] - j["y_p"]).to_numpy() <= radius_m]
    return a[~a["index"].isin(near)].drop(columns="index")


def track_scans(detections: DetectionTable, cfg: DetectConfig = DEFAULT_CONFIG) -> pd.DataFrame:
    """Tracks of 2D laser detections: with a learned leg classifier, tracks its detections half
    believe in are dropped (mean score below ``laser.track_min_score``, or below the leg threshold
    when that is lower: a model whose scores run low, trained on little data, keeps its tracks; a
    track of single legs, scored at half their leg's, needs paired scans to stay); then each track's
    unseen scans between two detections are filled (``laser.fill_gaps_s``). With
    ``laser.people_from: leg_tracks`` the people come from leg tracks paired by their motion instead
    (``track_leg_people``)."""
    if cfg.laser.people_from == "leg_tracks":
        return track_leg_people(detections, cfg)
    floor = min(cfg.laser.track_min_score, float(detections.model["threshold"])) if detections.model else None
    return fill_gaps(track(detections, cfg, floor), detections.scan_times, cfg.laser.fill_gaps_s)
