"""Run stages up to a target: one hash, one skip rule, one record per stage, one event stream.

``run_stages`` is what every command calls: ``fipp extract`` is
``run_stages(recording, cfg, until="extract", force={"extract"})`` plus its own printing;
``fipp run`` is ``run_stages(recording, cfg, until="report", keep_going=True)``.
"""

from __future__ import annotations

import contextlib
import time
from collections.abc import Callable, Collection, Iterator, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from .. import layout, notices
from ..config import FippConfig
from ..errors import BadInputError, FippError
from ..schema import StageRecord, as_json, summary_digest
from ..session import Session, file_hash, sweep_stale_temporaries
from ..stages import Progress, Stage, StageContext, StageOutput, digest, plan_until, settings_hash, stage

StageBars = Callable[[str], "contextlib.AbstractContextManager[Progress]"]


@dataclass(frozen=True)
class StageEvent:
    """One event of a run: a stage ``start``\\ s, is ``done`` (status ``ran`` or ``skipped``) or ``failed``."""

    stage: str
    kind: str
    status: str | None = None
    seconds: float = 0.0
    outputs: tuple[str, ...] = ()
    error: str | None = None


StageEvents = Callable[[StageEvent], None]


@dataclass(frozen=True)
class StageRun:
    """What the runner did with one stage: ``ran``, ``skipped`` (current) or ``failed``; seconds; outputs."""

    name: str
    status: str
    seconds: float
    outputs: tuple[str, ...] = ()


@dataclass(frozen=True)
class RunResult:
    """The stages run on one recording or session, and what they returned."""

    session: Session
    stages: tuple[StageRun, ...]
    outputs: Mapping[str, StageOutput]  # the stages that ran in this call
    errors: tuple[tuple[str, FippError], ...] = ()  # may_fail stages that could not run (keep_going), and why

    def status(self, name: str) -> str | None:
        return next((s.status for s in self.stages if s.name == name), None)

    def summary_of(self, name: str) -> dict[str, Any]:
        """The stage's summary: returned by this run, else as recorded (empty when it failed)."""
        if name in self.outputs:
            return dict(self.outputs[name].summary)
        return self.session.info.summary(name)

    @property
    def validation_passed(self) -> bool | None:
        if any(n == "validate" for n, _ in self.errors):
            return None
        passed = self.summary_of("validate").get("passed")
        return passed if isinstance(passed, bool) else None

    @property
    def query(self) -> dict[str, Any] | None:
        if any(n == "plan" for n, _ in self.errors):
            return None
        q = self.summary_of("plan").get("query")
        return q if isinstance(q, dict) else None

    @property
    def report(self) -> dict[str, str]:
        rec = self.session.info.stage("report")
        return {} if rec is None else {n: str(self.session.file(n)) for n in rec.outputs}

    def summary(self) -> dict[str, Any]:
        """JSON-able summary (what ``fipp run --json`` prints per recording)."""
        return {
            "session": str(self.session.path),
            "source": self.session.info.source.path,
            "stages": {s.name: {"status": s.status, "seconds": round(s.seconds, 3)} for s in self.stages},
            "validation_passed": self.validation_passed,
            "query": self.query,
            "report": self.report,
            "errors": {name: str(exc) for name, exc in self.errors},
        }


def default_session_dir(recording: str | Path) -> Path:
    """Where a session for a recording goes when no -o is given: ``./<name>.fipp``."""
    p = Path(recording)
    name = p.name.rstrip("/") or "session"
    return Path.cwd() / f"{Path(name).stem}.fipp"


def is_session_dir(path: Path) -> bool:
    return path.is_dir() and (path / layout.SESSION).is_file()


def _file_digest(session: Session, name: str) -> str | None:
    p = session.file(name)
    return file_hash(p) if p.is_file() else None


def stage_hashes(session: Session, st: Stage, cfg: FippConfig, params: Any = None,
                 source_hash: str | None = None) -> tuple[str, str]:
    """(inputs hash, settings hash) of ``st`` on ``session`` as it is now (ingest: of the
    recording whose ``file_hash`` is ``source_hash``)."""
    conf = settings_hash(cfg.to_dict(), st.settings)
    if st.name == "ingest":  # a detector model retrained in place under the same name is another input
        model = cfg.detect.model_path
        if model and Path(model).is_file():
            return digest(source_hash, params, file_hash(model)), conf
        return digest(source_hash, params), conf
    files = {name: _file_digest(session, name) for name in st.reads}
    upstream: dict[str, Any] = {}
    if st.hash_upstream:
        info = session.info
        for name in st.upstream:
            rec = info.stage(name)
            upstream[name] = None if rec is None else [rec.inputs_hash, rec.config_hash, rec.outputs, rec.error]
    return digest(files, upstream, params), conf


def record_is_current(session: Session, rec: StageRecord | None, inputs_hash: str, config_hash: str,
                      name: str | None = None) -> bool:
    """The skip rule: same inputs and settings, no error, every output on disk as recorded and (given
    the stage's ``name``) its summary as recorded (a record without a summary hash is stale)."""
    if rec is None or rec.error is not None or rec.inputs_hash != inputs_hash or rec.config_hash != config_hash:
        return False
    if name is not None and session.info.summary_matches(name) is not True:
        return False
    return bool(rec.outputs) and all(_file_digest(session, n) == h for n, h in rec.outputs.items())


def _summary_problem(session: Session, name: str) -> str | None:
    """Why stage ``name``'s recorded summary cannot be taken as is: edited since it was recorded, or
    recorded by an older fipp (no summary hash); None when it hashes as recorded."""
    info = session.info
    ok = info.summary_matches(name)
    if ok:
        return None
    what = "summary or the sections ingest wrote (source, time, tracks, ...)" if name == "ingest" else "summary"
    again = (f"fipp ingest {info.source.path} -o {session.path}" if name == "ingest"
             else f"fipp {name} {session.path}")
    if ok is False:
        return (f"stages.{name}: its {what} changed since {name} recorded it (no longer hashes as its "
                f"summary_hash); run '{again}' again")
    return f"stages.{name}: its record predates summary hashes (an older fipp wrote it); run '{again}' again"


def is_current(session: Session, name: str, cfg: FippConfig, params: Any = None) -> bool:
    """True when stage ``name`` of ``session`` would be skipped with these settings and parameters."""
    st = stage(name)
    if not session.exists():
        return False
    source_hash = None
    if name == "ingest":
        source = Path(session.info.source.path)
        if not source.exists():
            return True  # the recording moved away: the session is all there is
        source_hash = file_hash(source)
    ins, conf = stage_hashes(session, st, cfg, params, source_hash)
    return record_is_current(session, session.info.stage(name), ins, conf, name)


@contextlib.contextmanager
def _no_bar(label: str) -> Iterator[Progress]:
    yield lambda done, total: None


def run_stages(target: str | Path | Session, cfg: FippConfig, *, until: str = "report", out: str | Path | None = None,
               fmt: str | None = None, params: Mapping[str, Any] | None = None, force: Collection[str] = (),
               upstream: bool = True, keep_going: bool = False, bars: StageBars | None = None,
               events: StageEvents | None = None, mapper: Any = None) -> RunResult:
    """Run ``until`` and (with ``upstream``) every stage it needs on a recording or session.

    ``target`` is a recording (ingested into ``out``, default ``./<name>.fipp``, unless that
    folder holds a current session of it) or a session folder. A stage is skipped when
    current (:func:`record_is_current`) unless named in ``force``. ``params`` maps a stage to
    its request parameters (hashed into its inputs). With ``keep_going``, a FippError of a
    ``may_fail`` stage is recorded in session.json, reported as a ``failed`` event, returned
    in ``RunResult.errors``, and the run goes on; otherwise it propagates. ``mapper``
    (``pipeline.split.Mapper``) is handed to the stages that split their work by time windows.
    """
    session, source = _resolve(target, out)
    for folder in {session.path, session.path.parent}:  # temporaries of runs killed before they could clean up
        for stale in sweep_stale_temporaries(folder):
            notices.warn(f"removed {stale.name}, left by a killed run", folder)
    run = _Run(session, source, cfg, fmt, dict(params or {}), force, upstream, keep_going, bars or _no_bar,
               events or (lambda event: None))
    if mapper is not None:
        from ..flow.stage import MAPPER

        run.shared[MAPPER] = mapper
    todo = plan_until(until) if upstream else (*_stale_upstream(session, until), stage(until))
    for st in todo:
        run.one(st)
    return RunResult(session, tuple(run.runs), run.outputs, tuple(run.errors))


@dataclass
class _Run:
    """One call of :func:`run_stages`: its arguments, and what it did so far."""

    session: Session
    source: Path | None
    cfg: FippConfig
    fmt: str | None
    params: dict[str, Any]
    force: Collection[str]
    upstream: bool
    keep_going: bool
    bars: StageBars
    emit: StageEvents
    shared: dict[str, Any] = field(default_factory=dict)  # objects shared between the stages (the flow field)
    runs: list[StageRun] = field(default_factory=list)
    outputs: dict[str, StageOutput] = field(default_factory=dict)
    errors: list[tuple[str, FippError]] = field(default_factory=list)
    warned: set[str] = field(default_factory=set)  # legacy records warned about once per run

    def one(self, st: Stage) -> None:
        """Skip ``st`` when current, else run it and record it (or its error, under ``keep_going``)."""
        session, t0 = self.session, time.perf_counter()
        self.emit(StageEvent(st.name, "start"))
        if st.name == "ingest" and self.source is None:  # a session given as is: its files as ingest wrote them
            if session.info.stage(st.name) is not None:  # (a session made by hand has no ingest record)
                check_outputs(session, st.name, self.warned)
            self._done(StageRun(st.name, "skipped", 0.0, ()))
            return
        p = self.params.get(st.name)
        if st.name == "ingest":
            p = {"format": self.fmt} if self.fmt else None
            rec = _readable_record(session, st.name)
            # only to compare
            source_hash = file_hash(self.source) if rec is not None and self.source is not None else None
        else:
            rec, source_hash = session.info.stage(st.name), None
        ins, conf = stage_hashes(session, st, self.cfg, p, source_hash)
        if rec is not None and rec.error is None and session.info.summary_matches(st.name) is False:
            notices.warn(f"stages.{st.name}: its summary changed since {st.name} recorded it; running {st.name} "
                         "again", session.file(layout.SESSION))
        if st.name not in self.force and record_is_current(session, rec, ins, conf, st.name):
            outs = tuple(rec.outputs) if rec is not None else ()
            self._done(StageRun(st.name, "skipped", time.perf_counter() - t0, outs))
            return
        if not self.upstream:  # the stage reads what its upstream stages wrote: as they recorded it
            for name in plan_until(st.name)[:-1]:
                rec_u = session.info.stage(name.name)
                if rec_u is not None and rec_u.error is None:
                    check_outputs(session, name.name, self.warned)
        result = self._compute(st, p, ins, conf, t0)
        if result is not None:
            self._record(st, p, ins, conf, t0, result)

    def _done(self, run: StageRun) -> None:
        self.runs.append(run)
        self.emit(StageEvent(run.name, "done", run.status, run.seconds, run.outputs))

    def _compute(self, st: Stage, p: Any, ins: str, conf: str, t0: float) -> StageOutput | None:
        """The stage's result; None when it failed and the run goes on (its error recorded)."""
        session, ingest = self.session, st.name == "ingest"
        ctx = StageContext(session, self.cfg, p, source=self.source if ingest else None,
                           fmt=self.fmt if ingest else None, shared=self.shared)
        before = _snapshot(session) if not ingest else None
        try:
            with self.bars(st.name) as bar:
                ctx.progress = bar
                return st.compute()(ctx)
        except BaseException as exc:
            if before is not None:  # nothing half-written: files this failed stage wrote go
                _remove_new(session, before)
            if not (isinstance(exc, FippError) and self.keep_going and st.may_fail):
                raise
            assert isinstance(exc, FippError)
            seconds = time.perf_counter() - t0
            session.record_stage(st.name, StageRecord(ins, conf, {}, seconds, str(exc)))
            self.errors.append((st.name, exc))
            self.runs.append(StageRun(st.name, "failed", seconds))
            self.emit(StageEvent(st.name, "failed", "failed", seconds, error=str(exc)))
            return None

    def _record(self, st: Stage, p: Any, ins: str, conf: str, t0: float, result: StageOutput) -> None:
        """Record a stage that ran: its hashes, outputs, seconds and summary."""
        session = self.session
        seconds = time.perf_counter() - t0
        if st.name == "ingest":  # the bytes ingest read, hashed while it read them
            ins, conf = stage_hashes(session, st, self.cfg, p, session.info.source.sha256_16)
        summary = as_json(result.summary)  # as session.json gives it back: what the hash covers
        sections = session.info.ingest_sections() if st.name == "ingest" else None
        record = StageRecord(ins, conf, {n: _file_digest(session, n) for n in result.outputs}, seconds, None,
                             summary, summary_digest(summary, sections))
        session.record_stage(st.name, record)
        self.outputs[st.name] = result
        self._done(StageRun(st.name, "ran", seconds, result.outputs))


def _snapshot(session: Session) -> dict[str, tuple[int, int]]:
    """(mtime ns, size) of every file in the session folder."""
    out = {}
    for f in session.path.iterdir() if session.path.is_dir() else ():
        if f.is_file():
            st = f.stat()
            out[f.name] = (st.st_mtime_ns, st.st_size)
    return out


def _remove_new(session: Session, before: dict[str, tuple[int, int]]) -> None:
    """Remove the files written since ``before`` (a failed stage's partial outputs), session.json aside."""
    for name, sig in _snapshot(session).items():
        if name != layout.SESSION and before.get(name) != sig:
            (session.path / name).unlink(missing_ok=True)


def _stale_upstream(session: Session, until: str) -> tuple[Stage, ...]:
    """The upstream stages of ``until`` (ingest aside) whose successful record predates summary hashes:
    run again before ``until`` (stale, not an error) when a command runs ``until`` alone."""
    if not session.exists():
        return ()
    info = session.info
    out = []
    for st in plan_until(until)[:-1]:
        rec = info.stage(st.name)
        if st.name != "ingest" and rec is not None and rec.error is None and rec.summary_hash is None:
            out.append(st)
    return tuple(out)


def check_outputs(session: Session, name: str, warned: set[str] | None = None) -> None:
    """Refuse a session whose files of stage ``name`` are missing or not the ones its record hashed
    (``StageRecord.outputs``), or whose recorded summary (for ingest, with the session sections it
    wrote) no longer hashes as recorded (``StageRecord.summary_hash``): a deleted, cut or replaced
    file, or an edited number in session.json, is never taken as that stage's result. An ingest record
    older than summary hashes is taken with a warning (its recording may be gone; once per ``warned``)."""
    rec = session.info.stage(name)
    if rec is None or rec.error is not None:
        raise BadInputError(f"session.json holds no successful {name} record; run 'fipp {name}' again",
                            session.file(layout.SESSION))
    if not rec.outputs:
        raise BadInputError(f"session.json's {name} record lists no files; run 'fipp {name}' again",
                            session.file(layout.SESSION))
    for file, recorded in rec.outputs.items():
        now = _file_digest(session, file)
        if now is None:
            raise BadInputError(f"missing: {name} wrote it (session.json lists it); run 'fipp {name}' again",
                                session.file(file))
        if now != recorded:
            raise BadInputError(f"changed since {name} wrote it (its hash {now} is not the {recorded} session.json "
                                f"records); run 'fipp {name}' again", session.file(file))
    problem = _summary_problem(session, name)
    if problem is None:
        return
    if name == "ingest" and rec.summary_hash is None:
        if warned is None or name not in warned:
            notices.warn(problem.replace("; run", ": its numbers (time span, track counts) are not verified; run"),
                         session.file(layout.SESSION))
        if warned is not None:
            warned.add(name)
        return
    raise BadInputError(problem, session.file(layout.SESSION))


def _resolve(target: str | Path | Session, out: str | Path | None) -> tuple[Session, Path | None]:
    """The session to work in, and the recording to ingest (None for a session given as is)."""
    if isinstance(target, Session):
        return target.require(), None
    path = Path(target)
    if is_session_dir(path):
        if out is not None and Path(out).resolve() != path.resolve():
            raise BadInputError("is a session already; -o only applies when the input is a recording", path)
        session = Session(path).require()
        _ = session.info  # a session.json that does not fit the schema fails here, naming the key
        return session, None
    if not path.exists():
        raise BadInputError("no such file or folder", path)
    return Session(Path(out) if out is not None else default_session_dir(path)), path


def _readable_record(session: Session, name: str) -> StageRecord | None:
    """The record of ``name`` in a session folder about to be (re)written: None when the folder
    holds no session, or one that cannot be read (ingest then writes it anew)."""
    if not session.exists():
        return None
    try:
        return session.info.stage(name)
    except FippError:
        return None
