"""Run ``fipp validate`` (every protocol) on every real data set and model; print the numbers.

Usage: .venv/bin/python scripts/measure_validation.py [OUT_DIR] [--models paper,langevin,kernel]
       [--sets hotel,zara01,...] [--loo-tracks N]

Each (set, model) gets a session under OUT_DIR (default /tmp/fipp-validation) holding
validation.parquet, the figures and the summary in session.json. Prints one JSON object
per run, then markdown tables (the ones in docs/validation.md). THOR1 is also compared
with its published CLiFF-map.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

DATA = Path("/work/shared/data")
SETS = {
    "hotel": (DATA / "eth_ucy/biwi_hotel.txt", "eth-ucy", 0.4),
    "zara01": (DATA / "eth_ucy/crowds_zara01.txt", "eth-ucy", 0.4),
    "students003": (DATA / "eth_ucy/students003.txt", "eth-ucy", 0.4),
    "hermes-uo": (DATA / "hermes/uo-180-180-120.txt", "hermes", None),
    "hermes-bo": (DATA / "hermes/bo-360-090-090.txt", "hermes", None),
    "thor1": (DATA / "thor/exp-1-run-2.csv", "thor", None),
}
CLIFF = DATA / "thor/thor1_cliff.csv"


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("out", nargs="?", default="/tmp/fipp-validation")
    ap.add_argument("--models", default="langevin,kernel,paper")
    ap.add_argument("--sets", default=",".join(SETS))
    ap.add_argument("--loo-tracks", type=int, default=None)
    ap.add_argument("--protocols", default="reconstruction,loo,forecast")
    ap.add_argument("--tag", default="", help="suffix of the session folders (for variants)")
    ap.add_argument("--extra", action="append", default=[], metavar="PATH=VALUE",
                    help="another setting, e.g. validate.time_sampling=hold (repeatable)")
    ap.add_argument("--recording", action="append", default=[], metavar="NAME=PATH",
                    help="also validate a recording (e.g. a simulated sample bag)")
    args = ap.parse_args()

    from fipp_cli.config import FippConfig, replace_path
    from fipp_cli.pipeline import ensure_flow, open_or_ingest
    from fipp_cli.report.figures.validate import validation_figures
    from fipp_cli.validate import cliff_for, cliff_reference, validate_session, write_validation

    inputs = {k: SETS[k] for k in args.sets.split(",") if k}
    for spec in args.recording:
        name, path = spec.split("=", 1)
        inputs[name] = (Path(path), None, None)
    results = []
    for name, (path, fmt, dt) in inputs.items():
        for model in args.models.split(","):
            cfg = replace_path(FippConfig(), "extract.model", model)
            if dt is not None:
                cfg = replace_path(cfg, "ingest.dt_s", dt)
            if args.loo_tracks is not None:
                cfg = replace_path(cfg, "validate.loo_max_tracks", args.loo_tracks)
            for spec in args.extra:
                key, val = spec.split("=", 1)
                try:
                    value = json.loads(val)
                except json.JSONDecodeError:
                    value = val
                cfg = replace_path(cfg, key, value)
            t0 = time.perf_counter()
            session = open_or_ingest(path, Path(args.out) / f"{name}-{model}{args.tag}", cfg, fmt)
            field = ensure_flow(session, cfg)
            t1 = time.perf_counter()
            result = validate_session(session, field, cfg, args.protocols.split(","))
            t2 = time.perf_counter()
            cliff = cliff_for(field, CLIFF, cfg) if name == "thor1" else None
            ref = cliff_reference(session.read_tracks(), CLIFF, cfg) if name == "thor1" else None
            figs = validation_figures(result, field, session.path, cliff, cfg.validate.figure_tracks)
            summary = write_validation(session, result, cliff, figs, t2 - t0, ref)
            summary.pop("config")
            summary.update(set=name, extra=args.extra, extract_s=round(t1 - t0, 2), validate_s=round(t2 - t1, 2),
                           session=str(session.path))
            results.append(summary)
            print(json.dumps(summary), flush=True)
    print()
    print("| set | model | tracks | mean | median | p90 | pass | LOO tracks | LOO mean | LOO median | LOO p90 |")
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    def f3(v: float | None) -> str:
        return "n/a" if v is None else f"{v:.3f}"

    for r in results:
        print(f"| {r['set']} | {r['model']} | {r['tracks']} | {f3(r['mean_error_m'])} | {f3(r['median_error_m'])} | "
              f"{f3(r['p90_error_m'])} | {'yes' if r['passed'] else 'no'} | {r['loo_tracks']} | "
              f"{f3(r['loo_mean_error_m'])} | {f3(r['loo_median_error_m'])} | {f3(r['loo_p90_error_m'])} |")
    print()
    print(
        "| set | model | H (s) | cases | ADE flow | ADE CVM | ADE blend | ADE static | FDE flow | FDE CVM | FDE blend "
        "| FDE static | best ADE |"
    )
    print("|---|---|---|---|---|---|---|---|---|---|---|---|---|")
    for r in results:
        for h, s in r["forecast"].items():
            cand = {k: s[f"{k}_ade_m"] for k in ("flow", "cvm", "blend", "static") if s.get(f"{k}_ade_m") is not None}
            best = min(cand, key=cand.get) if cand else "n/a"
            print(
                f"| {r['set']} | {r['model']} | {h} | {s['cases']} | {f3(s['flow_ade_m'])} | {f3(s['cvm_ade_m'])} | "
                f"{f3(s['blend_ade_m'])} | {f3(s.get('static_ade_m'))} | {f3(s['flow_fde_m'])} | "
                f"{f3(s['cvm_fde_m'])} | "
                f"{f3(s['blend_fde_m'])} | {f3(s.get('static_fde_m'))} | "
                f"{best} |"
            )
    for r in results:
        if "cliff" in r:
            print(f"\nCLiFF {r['set']} {r['model']}: {json.dumps(r['cliff'])}")
            print(f"CLiFF {r['set']} tracks themselves: {json.dumps(r['cliff_tracks_reference'])}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
