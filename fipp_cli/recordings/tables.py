"""Trajectory tables from public pedestrian datasets, and a documented generic CSV.

=========  ==================================  ===========  ===========================
format     columns                             units        frame period
=========  ==================================  ===========  ===========================
eth-ucy    ``frame ped_id x y`` (whitespace)   metres       ``--dt`` required: seconds
                                                            between consecutive frame
                                                            numbers present (0.4 for
                                                            frames 0, 10, 20 of zara01)
hermes     ``ID FRAME X Y Z`` (whitespace)     centimetres  16 frames/s (``--dt``
                                                            overrides)
thor       ``time_s,id,x,y,speed,angle``       m, m/s, rad  timestamps in the file
csv        header ``t,id,x,y[,vx,vy]``         s, m, m/s    timestamps in the file
=========  ==================================  ===========  ===========================

Files are parsed as numbers only (never evaluated). A bad file raises BadInputError
naming the file and the cause.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from .. import notices
from ..config.ingest import DT_RANGE_S, IngestConfig
from ..errors import BadInputError, UsageError
from ..tracks import Tracks, VelocitySource, make_table
from . import door

HERMES_FPS = 16.0
TABLE_FORMATS: tuple[str, ...] = ("eth-ucy", "hermes", "thor", "csv")


def _read_numeric(path: Path, sep: str | None, ncols: tuple[int, ...], header: bool = False) -> pd.DataFrame:
    try:
        if sep is None:
            df = pd.read_csv(path, sep=r"\s+", header=None, comment="#", engine="c", dtype=float)
        else:
            df = pd.read_csv(path, sep=sep, header=0 if header else None, comment="#", skipinitialspace=True)
    except FileNotFoundError:
        raise BadInputError("no such file", path) from None
    except pd.errors.EmptyDataError:
        raise BadInputError("empty table", path) from None
    except (ValueError, pd.errors.ParserError, UnicodeDecodeError) as exc:
        raise BadInputError(f"not a numeric table: {str(exc).splitlines()[0]}", path) from None
    if df.empty:
        raise BadInputError("empty table", path)
    if df.shape[1] not in ncols:
        raise BadInputError(
            f"expected {' or '.join(map(str, ncols))} columns, found {df.shape[1]}", path
        )
    return df


#: rows whose frame number is off the table's frame step are dropped (warned, naming their lines) up to
#: this share of the rows; more is refused: the table's frames do not follow one step, so no time base fits
MAX_OFF_STEP_SHARE = 0.01


def check_dt(dt: float, path: Path) -> None:
    """Refuse a frame period outside :data:`DT_RANGE_S`, naming ``--dt`` (the option, not the table, is wrong)."""
    lo, hi = DT_RANGE_S
    if not (math.isfinite(dt) and lo <= dt <= hi):
        raise UsageError(f"--dt {dt:g} (ingest.dt_s) is outside the allowed range {lo:g} to {hi:g} s (the seconds "
                         "between consecutive frame numbers, e.g. 0.4 for zara01)", path)


def _mode(values: np.ndarray) -> float:
    """The most common value, float copies within 1e-6 of their size counted as one (the smallest of
    equally common ones); the group's median is returned, not a value rounded to the tolerance."""
    tol = 1e-6 * max(float(np.median(np.abs(values))), 1e-12)
    with np.errstate(over="ignore", invalid="ignore"):
        keys = np.round(values / tol)
    _, inverse, counts = np.unique(keys, return_inverse=True, return_counts=True)
    return float(np.median(values[inverse == int(np.argmax(counts))]))


def frame_grid(frames: np.ndarray, ids: np.ndarray | None = None) -> tuple[float, float, np.ndarray]:
    """The table's frame step, its phase, and which rows lie on that grid.

    The step is the most common spacing between one pedestrian's consecutive frame numbers (``ids``
    given), else between the frame numbers present: a gcd of all spacings would let one frame
    number off the step (5003 among 5000, 5010) or a fractional one (5000.5) shrink the step and
    rescale every time of the table 10-20x, and a pedestrian's own spacing stays the step (9 and 11
    around a shifted row, never 1) however many rows are off it. The phase is the most common
    remainder of the frame numbers by the step."""
    u = np.unique(frames)
    if len(u) < 2:
        return 1.0, float(u[0]) if len(u) else 0.0, np.ones(len(frames), bool)
    d = np.diff(u)
    if ids is not None:
        order = np.lexsort((frames, ids))
        f, i = frames[order], ids[order]
        own = np.diff(f)[(i[1:] == i[:-1]) & (np.diff(f) > 0)]
        d = own if len(own) else d
    step = _mode(d)
    phase = _mode(np.mod(frames, step))
    k = (frames - phase) / step
    on = np.abs(k - np.round(k)) <= 1e-6
    return step, phase, on


def frame_step(frames: np.ndarray) -> float:
    """Spacing of the frame numbers present (1 if only one): see :func:`frame_grid`."""
    return frame_grid(np.asarray(frames, dtype=np.float64))[0]


def _data_lines(path: Path, n_rows: int) -> np.ndarray:
    """Line numbers (1-based) of the table's data rows: lines with content before any ``#`` (what pandas
    reads); the row numbers themselves when the file does not split that way. Only on the error path."""
    try:
        lines = path.read_text(errors="replace").splitlines()
    except OSError:
        lines = []
    numbers = np.array([i for i, ln in enumerate(lines, 1) if ln.split("#", 1)[0].strip()], dtype=np.int64)
    return numbers if len(numbers) == n_rows else np.arange(1, n_rows + 1)


def _shown(values: np.ndarray, limit: int = 5) -> str:
    shown = ", ".join(str(int(v)) for v in values[:limit])
    return shown + (f" and {len(values) - limit} more" if len(values) > limit else "")


def read_eth_ucy(path: Path, dt: float | None, cfg: IngestConfig | None = None) -> Tracks:
    """ETH/UCY ``frame ped_id x y``; ``dt`` is the period between consecutive present frames.

    Rows off the frame step are dropped with a warning naming their lines (up to
    :data:`MAX_OFF_STEP_SHARE` of the rows), else the table is refused: never rescaled silently."""
    if dt is None:
        raise UsageError(
            f"{path}: ETH/UCY tables carry no frame period; pass --dt (seconds between "
            "consecutive frame numbers present, e.g. 0.4 for zara01's frames 0, 10, 20)"
        )
    check_dt(dt, path)
    df = _read_numeric(path, None, (4,))
    frames = df[0].to_numpy()
    if not np.isfinite(frames).all():
        raise BadInputError("frame numbers must be finite", path)
    step, _, on = frame_grid(frames, df[1].to_numpy())
    if not on.all():
        off = np.flatnonzero(~on)
        lines = _data_lines(path, len(frames))[off]
        what = (f"{len(off)} of {len(frames)} rows have a frame number off the table's frame step of {step:g}, "
                f"at line(s) {_shown(lines)} (the first: frame {frames[off[0]]:g})")
        if len(off) > MAX_OFF_STEP_SHARE * len(frames):
            raise BadInputError(f"{what}: the frame numbers follow no one step (more than "
                                f"{MAX_OFF_STEP_SHARE:.0%} of the rows), so --dt gives no time base; fix or "
                                "convert the table (csv: t,id,x,y)", path)
        notices.warn(f"{what}: dropped", path)
    t = (frames[on] - frames[on].min()) / step * dt
    table, src = _make(path, cfg, t, df[1].to_numpy()[on], df[2].to_numpy()[on], df[3].to_numpy()[on])
    return Tracks(table, "world", src)


def read_hermes(path: Path, dt: float | None, cfg: IngestConfig | None = None) -> Tracks:
    """HERMES ``ID FRAME X Y Z`` in centimetres at 16 frames/s (``dt`` per frame number)."""
    if dt is not None:
        check_dt(dt, path)
    df = _read_numeric(path, None, (5,))
    period = (1.0 / HERMES_FPS) if dt is None else dt
    t = df[1].to_numpy() * period
    table, src = _make(path, cfg, t, df[0].to_numpy(), df[2].to_numpy() / 100.0, df[3].to_numpy() / 100.0)
    return Tracks(table, "world", src)


def read_thor(path: Path, dt: float | None, cfg: IngestConfig | None = None) -> Tracks:
    """THOR ``time_s,id,x,y,speed,angle`` (velocity from speed and motion angle)."""
    df = _read_numeric(path, ",", (6,))
    try:
        arr = df.to_numpy(dtype=float)
    except ValueError:
        raise BadInputError("THOR table holds non-numeric values", path) from None
    speed, ang = arr[:, 4], arr[:, 5]
    with np.errstate(invalid="ignore", over="ignore"):
        vx, vy = speed * np.cos(ang), speed * np.sin(ang)
    # a speed is a magnitude: a negative one would reverse the velocity silently (its row is dropped, counted)
    table, src = _make(path, cfg, arr[:, 0], arr[:, 1], arr[:, 2], arr[:, 3], vx, vy, given="table",
                       drop=(~(speed < 0), "a negative speed (a speed is a magnitude)"))
    return Tracks(table, "world", src)


def read_generic_csv(path: Path, dt: float | None, cfg: IngestConfig | None = None) -> Tracks:
    """Generic CSV with header ``t,id,x,y`` and optional ``vx,vy`` (s, m, m/s)."""
    df = _read_numeric(path, ",", tuple(range(1, 64)), header=True)
    df.columns = [str(c).strip().lower() for c in df.columns]
    need = ["t", "id", "x", "y"]
    missing = [c for c in need if c not in df.columns]
    if missing:
        raise BadInputError(f"CSV lacks column(s) {', '.join(missing)} (need header t,id,x,y[,vx,vy])", path)
    try:
        num = df.apply(pd.to_numeric, errors="raise")
    except (ValueError, TypeError) as exc:
        raise BadInputError(f"non-numeric value in CSV: {exc}", path) from None
    has_v = "vx" in num.columns and "vy" in num.columns
    table, src = _make(
        path, cfg, num["t"], num["id"], num["x"], num["y"],
        num["vx"] if has_v else None, num["vy"] if has_v else None, given="table",
    )
    return Tracks(table, "world", src)


def _make(path: Path, cfg: IngestConfig | None, t: Any, ids: Any, x: Any, y: Any, vx: Any = None, vy: Any = None,
          given: VelocitySource = "table",
          drop: tuple[np.ndarray, str] | None = None) -> tuple[pd.DataFrame, VelocitySource]:
    """The table after the checks at the door (``fipp_cli.recordings.door``): rows with a non-finite
    or impossible time, id or position (or not in the format's ``drop`` = (rows to keep, why)) dropped
    with one warning, and guards on its size."""
    cfg = cfg or IngestConfig()
    with np.errstate(invalid="ignore", over="ignore"):
        t = np.asarray(t, dtype=np.float64)
        ok_t = np.isfinite(t) & (np.abs(t) < 9.2e9)
        t_ns = np.where(ok_t, np.round(np.where(ok_t, t, 0.0) * 1e9), 0).astype(np.int64)
    has_v = vx is not None and vy is not None
    rows = door.Rows(t_ns, np.asarray(ids, dtype=np.float64), np.asarray(x, dtype=np.float64),
                     np.asarray(y, dtype=np.float64), np.asarray(vx, dtype=np.float64) if has_v else None,
                     np.asarray(vy, dtype=np.float64) if has_v else None)
    if drop is not None:
        rows.keep(drop[0], drop[1])
        ok_t = ok_t[drop[0]]
    rows.keep(ok_t, "a non-finite time or one beyond +-9.2e9 s")
    rows = door.admit(rows, "table", path, cfg)
    if not len(rows.t_ns):
        raise BadInputError("table holds no usable positions", path)
    door.guard_tracks(rows.t_ns, np.asarray(rows.ids, dtype=np.int64), "table", path, cfg)
    door.float_seconds_collisions(rows.t_ns, "table", path)
    return make_table(rows.t_ns / 1e9, rows.ids, rows.x, rows.y, rows.vx, rows.vy, given=given)


TABLE_READERS: dict[str, Callable[[Path, float | None, IngestConfig | None], Tracks]] = {
    "eth-ucy": read_eth_ucy,
    "hermes": read_hermes,
    "thor": read_thor,
    "csv": read_generic_csv,
}


def sniff_table(path: Path) -> str | None:
    """Guess a table format from the first lines (None when it looks like none)."""
    try:
        with open(path, errors="strict") as fh:
            lines = [ln for ln in (fh.readline() for _ in range(5)) if ln.strip()]
    except (OSError, UnicodeDecodeError):
        return None
    if not lines:
        return None
    first = lines[0].strip()
    if "," in first:
        head = [c.strip().lower() for c in first.split(",")]
        if head[:4] == ["t", "id", "x", "y"]:
            return "csv"
        if len(head) == 6 and _all_numeric(head):
            return "thor"
        return None
    cols = first.split()
    if _all_numeric(cols):
        if len(cols) == 4:
            return "eth-ucy"
        if len(cols) == 5:
            return "hermes"
    return None


def _all_numeric(cells: list[str]) -> bool:
    try:
        [float(c) for c in cells]
    except ValueError:
        return False
    return True


def read_table(path: str | Path, fmt: str, dt: float | None = None, cfg: IngestConfig | None = None) -> Tracks:
    """Read a trajectory table of format ``fmt`` into Tracks (frame 'world')."""
    path = Path(path)
    if fmt not in TABLE_READERS:
        raise UsageError(f"unknown table format {fmt!r}; known: {', '.join(TABLE_FORMATS)}")
    if not path.is_file():
        raise BadInputError("no such file", path)
    tracks = TABLE_READERS[fmt](path, dt, cfg)
    if len(tracks) == 0:
        raise BadInputError("table holds no finite positions", path)
    return tracks
