"""fipp.mcap's JSON encoder: ``write_mcap`` with today's ``message_json`` (orjson) against ``json.dumps``
(the encoder before), on the same sessions and the same content.

The writer alone is timed (the session's report data is read once before), ``--repeats`` times each,
interleaved, median wall clock; the ratio is today's over ``json``'s in the same run. Also checked: both
files hold the same messages (decoded, compared as JSON values). Sessions: folders made by ``fipp run``
or ``fipp extract`` (e.g. ``fipp run sample_data/single_flow.bag -o /tmp/f/demo``).
Last line: one JSON object, session -> {today_s, json_s, ratio, same_messages}.
"""

from __future__ import annotations

import argparse
import json
import statistics
import tempfile
import time
from pathlib import Path
from typing import Any

from mcap.reader import make_reader

from fipp_cli.config import FippConfig
from fipp_cli.flow.field import FlowField
from fipp_cli.report import foxglove as fx
from fipp_cli.report.metrics import collect
from fipp_cli.session import Session


def _json_dumps(msg: dict[str, Any]) -> bytes:
    return json.dumps(msg, separators=(",", ":"), allow_nan=False).encode()


def _messages(path: Path) -> list[tuple[str, int, Any]]:
    with open(path, "rb") as fh:
        return [(ch.topic, m.log_time, json.loads(m.data)) for _, ch, m in make_reader(fh).iter_messages()]


def bench(session_dir: Path, repeats: int) -> dict[str, float]:
    session = Session(session_dir)
    cfg = FippConfig()
    data = collect(session, cfg, FlowField.load(session.file("flow.npz")), "bench")
    today = fx.message_json
    times: dict[str, list[float]] = {"today": [], "json": []}
    with tempfile.TemporaryDirectory() as tmp:
        for _ in range(repeats):
            for name, encoder in (("today", today), ("json", _json_dumps)):
                fx.message_json = encoder  # type: ignore[assignment]  # write_mcap looks it up at call time
                try:
                    t = time.perf_counter()
                    fx.write_mcap(data, cfg, Path(tmp) / f"{name}.mcap")
                    times[name].append(time.perf_counter() - t)
                finally:
                    fx.message_json = today  # type: ignore[assignment]
        same = _messages(Path(tmp) / "today.mcap") == _messages(Path(tmp) / "json.mcap")
    a, b = statistics.median(times["today"]), statistics.median(times["json"])
    return {"today_s": round(a, 3), "json_s": round(b, 3), "ratio": round(a / b, 3), "same_messages": same}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("sessions", nargs="+", type=Path, help="session folders with flow.npz")
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args()
    result = {}
    for s in args.sessions:
        r = bench(s, args.repeats)
        result[str(s)] = r
        print(f"{s.name}: orjson {r['today_s']:.3f} s, json {r['json_s']:.3f} s, x{r['ratio']:.2f}, "
              f"same messages: {r['same_messages']}")
    print(json.dumps(result))


if __name__ == "__main__":
    main()
