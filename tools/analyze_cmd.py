"""`dockpilot analyze LOG...`: metrics, table/JSON, PNG plots, HTML report, Parquet of run logs.

Reads dockpilot MCAP run logs, MAVLink .tlog files (any autopilot or ground station) and CAN
logs (candump .log, .asc, .blf; decoded with --dbc, the project's DBC by default). Exit 0, or
2 with one line on stderr for bad input (missing file, not a log, truncated, unknown format,
a DBC that does not match).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any


def configure(p: argparse.ArgumentParser) -> None:
    """Add the `dockpilot analyze` arguments to parser p."""
    p.add_argument("logs", nargs="+", metavar="LOG", help=".mcap, .tlog or CAN log (.log/.asc/"
                   ".blf); several logs are compared")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument("--report", metavar="FILE.html", help="self-contained interactive report")
    p.add_argument("--plots", metavar="DIR", help="write PNG plots into DIR")
    p.add_argument("--dbc", metavar="FILE", help="DBC for CAN logs (default: the project's)")
    p.add_argument("--convert", choices=("parquet",), help="write one table per channel")
    p.add_argument("--out-dir", metavar="DIR",
                   help="where --convert writes (default: <log>_parquet/ beside each log)")
    p.add_argument("--partial", action="store_true",
                   help="analyse a log cut short (crash) up to its last complete record")


def flatten(d: Any, prefix: str = "") -> dict[str, Any]:
    """Nested dict -> {"a.b.c": value} (lists kept as values)."""
    if not isinstance(d, dict):
        return {prefix: d}
    out: dict[str, Any] = {}
    for k, v in d.items():
        if isinstance(v, dict):
            out.update(flatten(v, f"{prefix}{k}."))
        else:
            out[f"{prefix}{k}"] = v
    return out


def config_differences(configs: list[dict[str, Any]]) -> dict[str, list[Any]]:
    """Keys whose values differ between the runs' configurations: {key: [value per log]}."""
    flat = [flatten(c) for c in configs]
    keys = sorted({k for f in flat for k in f})
    return {k: [f.get(k) for f in flat] for k in keys if len({json.dumps(f.get(k), default=str)
                                                              for f in flat}) > 1}


def metrics_for(data: Any) -> dict[str, Any]:
    """The metrics of one log, by its kind."""
    from tools.analyze.metrics_run import run_metrics
    from tools.analyze.metrics_wire import can_metrics, tlog_metrics

    if data.kind == "mcap":
        return run_metrics(data)
    if data.kind == "tlog":
        return tlog_metrics(data)
    return can_metrics(data)


def _parquet_dir(out_dir: str | None, log_path: str, n_logs: int) -> Path:
    """Where --convert writes a log's tables: --out-dir (per log if several), else beside it."""
    stem = Path(log_path).stem
    if out_dir is None:
        return Path(log_path).with_name(stem + "_parquet")
    return Path(out_dir) / stem if n_logs > 1 else Path(out_dir)


def _fail(text: str) -> int:
    print(f"dockpilot analyze: error: {text}", file=sys.stderr)
    return 2


def run(args: argparse.Namespace) -> int:
    """Run `dockpilot analyze`; exit 0, or 2 on bad input (one line on stderr)."""
    from tools.analyze.model import AnalyzeError
    from tools.analyze.sources import load_log

    progress = not args.json and sys.stderr.isatty()
    try:
        if args.dbc:
            from tools.analyze.read_can import load_dbc

            load_dbc(args.dbc)
        logs = [load_log(p, dbc=args.dbc, progress=progress, allow_truncated=args.partial)
                for p in args.logs]
        rows = [metrics_for(d) for d in logs]
    except AnalyzeError as exc:
        return _fail(str(exc))
    comparison = None
    if len(logs) > 1:
        comparison = {"config_differences": config_differences([d.config for d in logs])}
    outputs = _write_outputs(args, logs, rows, comparison)
    if args.json:
        doc = dict(rows[0]) if len(rows) == 1 else {"logs": rows, "comparison": comparison}
        if outputs:
            doc["outputs"] = outputs
        print(json.dumps(doc, default=str))
    else:
        from tools.analyze.table import format_table

        print(format_table(rows, comparison))
        for path in outputs:
            print(f"  wrote {path}")
    return 0


def _write_outputs(args: argparse.Namespace, logs: list[Any], rows: list[dict[str, Any]],
                   comparison: dict[str, Any] | None) -> list[str]:
    """Plots, report and Parquet files asked for; returns the paths written."""
    written: list[str] = []
    if args.plots or args.report:
        from tools.analyze.figures import overlay

        figs = overlay(logs) if len({d.kind for d in logs}) == 1 else None
        if figs is None:  # mixed formats: draw the first log's kind only
            figs = overlay([d for d in logs if d.kind == logs[0].kind])
        if args.plots:
            from tools.analyze.plots import write_pngs

            written += [str(p) for p in write_pngs(figs, args.plots)]
        if args.report:
            from tools.analyze.report import write_report

            written.append(str(write_report(args.report, figs, rows, comparison)))
    if args.convert == "parquet":
        from tools.analyze.parquet import write_parquet

        for d in logs:
            written += [str(p) for p in write_parquet(d, _parquet_dir(args.out_dir, d.path,
                                                                      len(logs)))]
    return written
