"""The session folder every stage reads and writes, and its atomic writers.

What the folder holds, file by file: ``fipp_cli.layout``; the schema of ``session.json`` and
of the visibility map: ``fipp_cli.schema``. Every file is written atomically (a temporary
file in the same folder, then rename), so a reader never sees half a file.
"""

from __future__ import annotations

import contextlib
import hashlib
import io
import json
import os
import re
import shutil
import socket
import tempfile
import zipfile
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from . import layout
from .errors import BadInputError
from .schema import SessionInfo, StageRecord, VisibilityMap
from .tracks import RAW_COLUMNS, Tracks, validate_table

_TMP_OWNER = re.compile(re.escape(layout.TMP_PREFIX) + r"(\d+)@([^~/]+)~")


def tmp_prefix(name: str) -> str:
    """The prefix of a temporary file or folder for ``name``: it names the process that owns it
    (``.fipp-tmp-<pid>@<host>~<name>.``), so a later run can tell a temporary left by a killed
    run from one a running process is still writing."""
    return f"{layout.TMP_PREFIX}{os.getpid()}@{socket.gethostname()}~{name}."


def sweep_stale_temporaries(folder: str | Path) -> list[Path]:
    """Remove the temporaries in ``folder`` whose owning process (on this host) no longer runs
    (left by a run killed with SIGKILL or a power loss); return what was removed. Temporaries of
    live processes, of other hosts (a shared file system) and anything else are left alone."""
    folder = Path(folder)
    removed: list[Path] = []
    if not folder.is_dir():
        return removed
    host = socket.gethostname()
    for entry in folder.iterdir():
        m = _TMP_OWNER.match(entry.name)
        if m is None or m.group(2) != host or _alive(int(m.group(1))):
            continue
        if entry.is_dir() and not entry.is_symlink():
            shutil.rmtree(entry, ignore_errors=True)
        else:
            with contextlib.suppress(FileNotFoundError):
                entry.unlink()
        removed.append(entry)
    return removed


def _alive(pid: int) -> bool:
    if pid == os.getpid():
        return True
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # another user's live process
        return True
    return True


@contextlib.contextmanager
def atomic_path(dest: str | Path) -> Iterator[Path]:
    """Yield a temporary path beside ``dest``; rename it onto ``dest`` only on success."""
    dest = Path(dest)
    dest.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=tmp_prefix(dest.name), dir=dest.parent)
    os.close(fd)
    tmp_path = Path(tmp)
    try:
        yield tmp_path
        if tmp_path.is_file():
            os.chmod(tmp_path, 0o666 & ~_umask())  # mkstemp makes 0600; outputs follow the umask
        os.replace(tmp_path, dest)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            tmp_path.unlink()
        raise


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def write_bytes_atomic(dest: str | Path, data: bytes) -> None:
    """Write ``data`` to ``dest`` atomically."""
    with atomic_path(dest) as tmp:
        tmp.write_bytes(data)


def write_json_atomic(dest: str | Path, obj: Any) -> None:
    """Write ``obj`` as indented JSON atomically (NaN is refused)."""
    text = json.dumps(obj, indent=2, sort_keys=False, allow_nan=False, default=_json_default)
    write_bytes_atomic(dest, (text + "\n").encode())


def _json_default(obj: Any) -> Any:
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, Path):
        return str(obj)
    raise TypeError(f"not JSON serialisable: {type(obj).__name__}")


def write_tracks_atomic(dest: str | Path, df: pd.DataFrame) -> None:
    """Write the track table; on disk the id column is named ``track_id``."""
    write_parquet_atomic(dest, df.rename(columns={"id": "track_id"}))


def write_parquet_atomic(dest: str | Path, df: pd.DataFrame) -> None:
    """Write a DataFrame as Parquet (zstd) atomically."""
    with atomic_path(dest) as tmp:
        df.to_parquet(tmp, index=False, compression="zstd")


def write_npz_atomic(dest: str | Path, **arrays: np.ndarray) -> None:
    """Write arrays into a compressed .npz atomically (readable by plain numpy)."""
    with atomic_path(dest) as tmp:
        with open(tmp, "wb") as fh:
            np.savez_compressed(fh, allow_pickle=False, **arrays)


@contextlib.contextmanager
def staged_dir(dest: str | Path) -> Iterator[Path]:
    """Yield a temporary folder beside ``dest``; on success its files replace those in ``dest``.

    A new ``dest`` appears whole (one rename); an existing one gets its files replaced one by
    one, ``session.json`` last, so a reader never sees new tracks with old metadata. On
    failure the temporary folder is removed and ``dest`` is untouched.
    """
    dest = Path(dest)
    dest.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=tmp_prefix(dest.name), dir=dest.parent))
    try:
        yield tmp
        os.chmod(tmp, 0o777 & ~_umask())  # mkdtemp makes 0700
        if not dest.exists():
            os.replace(tmp, dest)
            return
        names = sorted(p.name for p in tmp.iterdir())
        for name in [n for n in names if n != layout.SESSION] + [n for n in names if n == layout.SESSION]:
            os.replace(tmp / name, dest / name)
        tmp.rmdir()
    finally:
        if tmp.exists():
            shutil.rmtree(tmp, ignore_errors=True)


def write_npz_streamed(dest: str | Path, arrays: dict[str, np.ndarray],
                       streamed: dict[str, tuple[Path, np.dtype, tuple[int, ...]]], chunk: int = 1 << 22) -> None:
    """A compressed .npz whose large members are copied from raw files in chunks.

    ``streamed`` maps a member name to (raw C-order file, dtype, shape); memory stays at
    one chunk whatever their size. The result is an ordinary npz (``np.load`` reads it).
    """
    import zipfile

    with atomic_path(dest) as tmp:
        with zipfile.ZipFile(tmp, "w", compression=zipfile.ZIP_DEFLATED, allowZip64=True) as zf:
            for name, arr in arrays.items():
                with zf.open(zip_member(f"{name}.npy"), "w", force_zip64=True) as fh:
                    np.lib.format.write_array(fh, np.asanyarray(arr), allow_pickle=False)
            for name, (raw, dtype, shape) in streamed.items():
                with zf.open(zip_member(f"{name}.npy"), "w", force_zip64=True) as fh, open(raw, "rb") as src:
                    header = {"descr": np.lib.format.dtype_to_descr(np.dtype(dtype)), "fortran_order": False,
                              "shape": tuple(int(v) for v in shape)}
                    np.lib.format.write_array_header_2_0(fh, header)
                    while block := src.read(chunk):
                        fh.write(block)


def zip_member(name: str, level: int | None = None) -> zipfile.ZipInfo:
    """A deflated zip member with a fixed timestamp: the same arrays give the same bytes, so a
    stage rerun on unchanged inputs writes an unchanged file (and what reads it stays current)."""
    info = zipfile.ZipInfo(name, date_time=(1980, 1, 1, 0, 0, 0))
    info.compress_type = zipfile.ZIP_DEFLATED
    if level is not None:
        info._compresslevel = level  # type: ignore[attr-defined]  # ZipFile.open reads it for this member
    return info


#: the identity of the files hashed (name, device, inode, size, mtime ns) -> their hash, so that one
#: process reads a file once however many stages check it (a skipped ``fipp run`` asks for
#: ``flow.npz`` four times, the recording twice)
_DIGESTS: dict[tuple[tuple[str, int, int, int, int], ...], str] = {}


def file_hash(path: str | Path, chunk: int = 1 << 20) -> str:
    """SHA-256 (first 16 hex digits) of a file or, for a folder, of its files in order.
    Files whose identity, size and modification time did not change are not read again."""
    path = Path(path)
    files = sorted(p for p in path.rglob("*") if p.is_file()) if path.is_dir() else [path]
    stats = [f.stat() for f in files]
    key = tuple((f.name, st.st_dev, st.st_ino, st.st_size, st.st_mtime_ns) for f, st in zip(files, stats, strict=True))
    cached = _DIGESTS.get(key)
    if cached is not None:
        return cached
    h = hashlib.sha256()
    for f in files:
        h.update(f.name.encode())
        with open(f, "rb") as fh:
            while block := fh.read(chunk):
                h.update(block)
    digest = h.hexdigest()[:16]
    if len(_DIGESTS) >= 4096:
        _DIGESTS.clear()
    _DIGESTS[key] = digest
    return digest


class Session:
    """A session folder: typed access to what the stages wrote."""

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)

    def file(self, name: str) -> Path:
        """The path of one of the folder's files (names in ``fipp_cli.layout``)."""
        return self.path / name

    def exists(self) -> bool:
        return (self.path / layout.SESSION).is_file()

    def require(self) -> Session:
        """Raise BadInputError unless this is a complete ingested session."""
        if not self.path.is_dir():
            raise BadInputError("no such session folder", self.path)
        if not self.exists():
            raise BadInputError(f"not a fipp session (no {layout.SESSION}); run 'fipp ingest' first", self.path)
        return self

    @property
    def info(self) -> SessionInfo:
        """``session.json``, checked against its schema (SchemaError, exit 2, when it does not fit)."""
        p = self.file(layout.SESSION)
        try:
            raw = p.read_bytes()
        except OSError as exc:
            raise BadInputError(f"cannot read session metadata: {exc.strerror or exc}", p) from None
        return SessionInfo.from_json(_parse_json(raw, p), str(p))

    def recorded(self, name: str) -> bool:
        """True when ``name`` is on disk and listed by a successful stage record: a file some stage
        left behind without its record (a killed run) is never taken for that stage's result."""
        if not self.file(name).is_file():
            return False
        try:
            stages = self.info.stages
        except BadInputError:
            return False
        return any(rec.error is None and name in rec.outputs for rec in stages.values())

    def write_info(self, info: SessionInfo) -> None:
        write_json_atomic(self.file(layout.SESSION), info.to_json())

    def record_stage(self, name: str, record: StageRecord) -> SessionInfo:
        """Replace stage ``name``'s record in session.json; return the new metadata."""
        info = self.info.with_stage(name, record)
        self.write_info(info)
        return info

    def read_tracks(self, raw: bool = False) -> Tracks:
        """Load tracks.parquet with its frame and velocity source. The values ingest read before cleaning
        them (``x_raw, y_raw, id_raw, rejected``, ``ingest.recorded_tracks``) only with ``raw``: the stages
        do not use them, and they are a third of the table's memory."""
        p = self.file(layout.TRACKS)
        try:
            columns = None
            if not raw:
                import pyarrow.parquet as pq

                names = pq.read_schema(p).names
                columns = [c for c in names if c not in RAW_COLUMNS]
            df = pd.read_parquet(p, columns=columns).rename(columns={"track_id": "id"})
        except Exception as exc:  # a cut or foreign file: pyarrow raises assorted kinds
            raise BadInputError(f"cannot read tracks: {type(exc).__name__}: {exc}"[:300], p) from None
        validate_table(df, str(p))
        info = self.info
        return Tracks(df, info.fixed_frame, info.tracks.velocity_source)

    def read_poses(self) -> pd.DataFrame | None:
        """poses.parquet (sensor pose per cloud frame), None when the session has no clouds."""
        p = self.file(layout.POSES)
        if not p.is_file():
            return None
        try:
            return pd.read_parquet(p)
        except Exception as exc:  # a cut or foreign file: pyarrow raises assorted kinds
            raise BadInputError(f"cannot read sensor poses: {type(exc).__name__}: {exc}"[:300], p) from None

    def read_visibility(self) -> VisibilityMap | None:
        """visibility.npz, checked (None when the session has no clouds)."""
        p = self.file(layout.VISIBILITY)
        if not p.is_file():
            return None
        arrays = load_npz(p, "the visibility map")
        return VisibilityMap.from_arrays(arrays, str(p))


#: bytes an .npz of a session may decompress to before it is refused (a guard against a small file
#: that inflates to gigabytes; fipp's own largest files stay below extract.max_output_mb)
MAX_NPZ_BYTES = 8 << 30


def load_npz(path: str | Path, what: str, max_bytes: int = MAX_NPZ_BYTES) -> dict[str, np.ndarray]:
    """Every array of an .npz, never unpickling; a cut, foreign or inflating file is a BadInputError."""
    path = Path(path)
    try:
        with zipfile.ZipFile(path) as zf:
            claimed = sum(i.file_size for i in zf.infolist())
    except (OSError, zipfile.BadZipFile, EOFError, ValueError) as exc:
        raise BadInputError(f"cannot read {what}: not a complete .npz ({type(exc).__name__}: {exc})"[:300],
                            path) from None
    if claimed > max_bytes:
        raise BadInputError(f"cannot read {what}: it would decompress to {claimed / 2**30:.1f} GiB, more than the "
                            f"{max_bytes / 2**30:.0f} GiB a session file may hold", path)
    try:
        with np.load(path, allow_pickle=False) as z:
            return {k: z[k] for k in z.files}
    except ValueError as exc:
        if "allow_pickle" in str(exc) or "Object arrays" in str(exc):
            raise BadInputError(f"cannot read {what}: it holds a Python object array, which fipp never loads",
                                path) from None
        raise BadInputError(f"cannot read {what}: {exc}"[:300], path) from None
    except (OSError, EOFError, zipfile.BadZipFile, KeyError, RuntimeError) as exc:
        raise BadInputError(f"cannot read {what}: {type(exc).__name__}: {exc}"[:300], path) from None
    except Exception as exc:  # zlib.error and the like: a damaged member
        raise BadInputError(f"cannot read {what}: damaged ({type(exc).__name__}: {exc})"[:300], path) from None


def _parse_json(raw: bytes, path: Path) -> Any:
    """JSON from bytes, every failure a BadInputError naming the file."""
    try:
        return json.loads(raw.decode("utf-8"))
    except UnicodeDecodeError:
        raise BadInputError("not UTF-8 text (not a fipp session.json)", path) from None
    except json.JSONDecodeError as exc:
        raise BadInputError(f"not valid JSON: {exc.msg} at line {exc.lineno} column {exc.colno}", path) from None
    except RecursionError:
        raise BadInputError("JSON nested too deeply", path) from None


def npz_bytes(**arrays: np.ndarray) -> bytes:
    """Compressed npz as bytes (for hashing or embedding)."""
    buf = io.BytesIO()
    np.savez_compressed(buf, allow_pickle=False, **arrays)
    return buf.getvalue()
