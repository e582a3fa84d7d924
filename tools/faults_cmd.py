"""`dockpilot faults`: the closed-loop fault campaign, one pass/fail row per fault.

    dockpilot faults [--runs N] [--rows 1,2,...] [--reduced] [--wire can|mavlink] [--seed S]
                     [--workers W | --dask ADDR] [--json] [--report FILE.md]

Runs every row of tools.campaign_rows in lockstep SIL: first the fault-free baseline of each
seeded case, then each (row, case) with its fault, judged twice (the fault happened, the
intended reaction happened) plus the row's bars. Prints one row per fault: runs, docked, safe
stops with their reasons, worst final lateral / heading error, docking time relative to the
same seeds without the fault, pass/fail. `--json`: {"passed": bool, "rows": [...]}. Exit 0
when every row passed, 1 otherwise, 2 on bad input. Rows listed in
tools.campaign_rows.PENDING_ROWS (none at present) are reported as NOT RUN and fail the
campaign. Row 7d runs the MAVLink SIL with signing on and tools.mavlink_attack in its pipe.
"""

from __future__ import annotations

import argparse
import json
import re
import statistics
import sys
from collections import Counter
from pathlib import Path
from typing import Any

from tools.campaign import DEFAULT_ROOT_SEED, Baseline, CaseJob, run_baseline, run_case
from tools.campaign_rows import PENDING_ROWS, ROWS, Row, finite_or_none, required_docked
from tools.executor import ExecutorSpec, add_executor_args, run_indexed
from tools.usage import UsageError

WIRES = ("all", "can", "mavlink")
_NUMBERS = re.compile(r"[-+]?\d+(\.\d+)?")


def configure(p: argparse.ArgumentParser) -> None:
    """Add the `dockpilot faults` arguments to parser p."""
    p.add_argument("--runs", type=int, default=None, metavar="N",
                   help="runs per row (default: each row's own, 100 for rows 1, 7c and 8, 20 else)")
    p.add_argument("--reduced", action="store_true",
                   help="a few runs per row (the reduced campaign of the test suite)")
    p.add_argument("--rows", default=None, metavar="KEYS",
                   help=f"comma-separated row keys (default all: {','.join(ROWS)})")
    p.add_argument("--scenario", metavar="FILE",
                   help="base scenario TOML of every case (default: the built-in one per vehicle)")
    p.add_argument("--wire", default="all", choices=WIRES,
                   help="only the rows of this vehicle wire (default all)")
    p.add_argument("--seed", type=int, default=DEFAULT_ROOT_SEED,
                   help=f"root seed >= 0 (default {DEFAULT_ROOT_SEED})")
    p.add_argument("--max-time", type=float, default=120.0, metavar="S",
                   help="simulated time limit per run [s] (default 120)")
    add_executor_args(p)
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument("--report", metavar="FILE.md", help="also write the table as Markdown")


def select_rows(text: str | None) -> tuple[list[Row], list[str]]:
    """(runnable rows, keys of rows not built yet) named by --rows (all when None)."""
    if text is None:
        return list(ROWS.values()), [p[0] for p in PENDING_ROWS]
    keys = [k.strip() for k in text.split(",") if k.strip()]
    unknown = [k for k in keys if k not in ROWS and k not in {p[0] for p in PENDING_ROWS}]
    if not keys or unknown:
        raise UsageError(f"--rows={text!r}: expected comma-separated keys from "
                         f"{', '.join([*ROWS, *(p[0] for p in PENDING_ROWS)])}")
    return [ROWS[k] for k in keys if k in ROWS], [k for k in keys if k not in ROWS]


def runs_of(row: Row, runs: int | None, reduced: bool) -> int:
    """Runs of `row`: --runs, or the reduced / full count of the row."""
    if runs is not None:
        return runs
    return row.reduced_runs if reduced else row.full_runs


def run_campaign(rows: list[Row], runs: int | None, reduced: bool, root_seed: int,
                 max_time_s: float, spec: ExecutorSpec | None = None,
                 progress: bool = True, scenario_path: str | None = None,
                 pending_keys: tuple[str, ...] = ()) -> dict[str, Any]:
    """Baselines, then every (row, run) case; returns {"passed", "rows", "seed"}. Rows of
    pending_keys are reported as NOT RUN (a failing row)."""
    n_of = {row.key: runs_of(row, runs, reduced) for row in rows}
    need: dict[tuple[str, str], int] = {}
    for row in rows:
        key = (row.vehicle, row.wire)
        need[key] = max(need.get(key, 0), n_of[row.key])
    base_jobs = [CaseJob("baseline", i, veh, root_seed, max_time_s, None, scenario_path, wire)
                 for (veh, wire), n in need.items() for i in range(n)]
    baselines: list[Baseline] = run_indexed(run_baseline, base_jobs, spec=spec,
                                            progress=progress, desc="faults: baselines")
    base_of = {(j.vehicle, j.wire, b.index): b for j, b in zip(base_jobs, baselines,
                                                                strict=True)}
    jobs = [CaseJob(row.key, i, row.vehicle, root_seed, max_time_s,
                    base_of[(row.vehicle, row.wire, i)], scenario_path, row.wire)
            for row in rows for i in range(n_of[row.key])]
    verdicts = run_indexed(run_case, jobs, spec=spec, progress=progress, desc="faults: runs")
    out_rows = []
    for row in rows:
        vs = [v for v in verdicts if v["row"] == row.key]
        out_rows.append(aggregate(row, vs, root_seed))
    for key, fault, criterion in PENDING_ROWS:
        if key in pending_keys:
            out_rows.append({"fault": fault, "key": key, "criterion": criterion, "runs": 0,
                             "docked": 0, "passed": False, "status": "NOT RUN",
                             "why": "the campaign has no judge for it yet"})
    return {"passed": all(r["passed"] for r in out_rows), "seed": root_seed, "rows": out_rows}


def _short_reason(text: str) -> str:
    """The first stage of a safe stop's reasons, numbers blanked (for counting kinds)."""
    first = text.split(" -> ")[0]
    return _NUMBERS.sub("#", first.split(": ")[0] if "estimator fault" in first else first)[:70]


def _figures(vs: list[dict[str, Any]]) -> dict[str, Any]:
    """Per detail key over the runs: [min, max] of numbers, count of True for booleans."""
    keys: dict[str, list[Any]] = {}
    for v in vs:
        for k, x in v.get("detail", {}).items():
            keys.setdefault(k, []).append(x)
    out: dict[str, Any] = {}
    for k, xs in keys.items():
        if all(isinstance(x, bool) for x in xs):
            out[k] = f"{sum(xs)}/{len(xs)}"
        elif all(isinstance(x, int | float) and not isinstance(x, bool) for x in xs):
            out[k] = [min(xs), max(xs)]
        elif k == "missing":
            out[k] = sorted({x for x in xs if x})
    return out


def aggregate(row: Row, vs: list[dict[str, Any]], root_seed: int) -> dict[str, Any]:
    """One campaign row from its run verdicts (pass/fail against the row's criterion)."""
    n = len(vs)
    docked = [v for v in vs if v["docked"]]
    need = required_docked(row, n)
    ratios = [v["time_ratio"] for v in docked if v.get("time_ratio") is not None]
    stops = Counter(_short_reason(s) for v in vs for s in v["safe_stops"])
    failures = []
    for v in vs:
        why = [name for name in ("happened", "reacted", "ok") if not v.get(name)]
        if row.require_docked and not v["docked"]:
            why.append(f"not docked: {v['reason']}")
        if why:
            failures.append({"index": v["index"], "failed": why, "reason": v["reason"],
                             "detail": v.get("detail", {})})
    passed = (n > 0 and all(v.get("happened") for v in vs) and all(v.get("reacted") for v in vs)
              and all(v.get("ok") for v in vs) and len(docked) >= need
              and not any("unhandled exception" in v["reason"] for v in vs))
    return {
        "key": row.key, "fault": row.fault, "criterion": row.criterion, "vehicle": row.vehicle,
        "wire": row.wire, "runs": n, "seeds": f"SeedSequence({root_seed}).spawn, runs 0..{n - 1}",
        "docked": len(docked), "required_docked": need, "passed": passed,
        "status": "PASS" if passed else "FAIL",
        "happened": sum(bool(v.get("happened")) for v in vs),
        "reacted": sum(bool(v.get("reacted")) for v in vs),
        "bars_ok": sum(bool(v.get("ok")) for v in vs),
        "safe_stops": dict(stops.most_common()),
        "worst_lateral_error_m": finite_or_none(max((v["final_lateral_error_m"] for v in docked),
                                                    default=None)),
        "worst_heading_error_deg": finite_or_none(max(
            (v["final_heading_error_deg"] for v in docked), default=None)),
        "time_ratio_median": statistics.median(ratios) if ratios else None,
        "time_ratio_max": max(ratios) if ratios else None,
        "figures": _figures(vs),
        "failures": failures[:5],
        "rerun": f"dockpilot faults --rows {row.key} --runs {n} --seed {root_seed}",
    }


def _f(x: Any, scale: float = 1.0, fmt: str = ".2f") -> str:
    return "-" if x is None else format(x * scale, fmt)


def format_table(result: dict[str, Any]) -> str:
    """Plain-text table: one line per row, then the safe-stop reasons and failures."""
    head = (f"{'row':<4}{'fault':<44}{'runs':>5}{'docked':>7}{'stops':>6}{'lat mm':>8}"
            f"{'hdg deg':>8}{'time x':>12}{'happ':>6}{'react':>6}  result")
    lines = [head]
    for r in result["rows"]:
        if r.get("status") == "NOT RUN":
            lines.append(f"{r['key']:<4}{r['fault'][:43]:<44}{'-':>5}{'-':>7}{'-':>6}{'-':>8}"
                         f"{'-':>8}{'-':>12}{'-':>6}{'-':>6}  NOT RUN ({r['why']})")
            continue
        ratio = f"{_f(r['time_ratio_median'])}/{_f(r['time_ratio_max'])}"
        lines.append(
            f"{r['key']:<4}{r['fault'][:43]:<44}{r['runs']:>5}{r['docked']:>7}"
            f"{sum(r['safe_stops'].values()):>6}{_f(r['worst_lateral_error_m'], 1000):>8}"
            f"{_f(r['worst_heading_error_deg'], 1, '.3f'):>8}{ratio:>12}"
            f"{r['happened']:>6}{r['reacted']:>6}  {r['status']}")
    for r in result["rows"]:
        for reason, count in list(r.get("safe_stops", {}).items())[:4]:
            lines.append(f"  row {r['key']} safe stop x{count}: {reason}")
        for fail in r.get("failures", [])[:2]:
            lines.append(f"  row {r['key']} run {fail['index']} failed {fail['failed']}: "
                         f"{json.dumps(fail['detail'], default=str)[:160]}")
    lines.append("campaign: " + ("PASSED" if result["passed"] else "FAILED"))
    return "\n".join(lines)


def format_markdown(result: dict[str, Any]) -> str:
    """The campaign table as Markdown (docs/reliability.md's measured table)."""
    lines = ["| row | fault | criterion | runs | docked | safe stops (reasons) | worst lateral / "
             "heading | time vs fault-free (median / max) | fault seen / reaction seen | key "
             "figures (min..max over runs) | result | re-run |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in result["rows"]:
        if r.get("status") == "NOT RUN":
            lines.append(f"| {r['key']} | {r['fault']} | {r['criterion']} | 0 | - | - | - | - | "
                         f"- | - | **NOT RUN**: {r['why']} | - |")
            continue
        stops = "; ".join(f"{c}x {k}" for k, c in r["safe_stops"].items()) or "none"
        figs = "; ".join(f"{k} {v[0]:.4g}..{v[1]:.4g}" if isinstance(v, list) and len(v) == 2
                         and all(isinstance(x, int | float) for x in v) else f"{k} {v}"
                         for k, v in r["figures"].items() if not k.startswith("t_"))
        lines.append(
            f"| {r['key']} | {r['fault']} | {r['criterion']} | {r['runs']} | {r['docked']} "
            f"(need {r['required_docked']}) | {stops} | {_f(r['worst_lateral_error_m'], 1000)} "
            f"mm / {_f(r['worst_heading_error_deg'], 1, '.3f')} deg | "
            f"{_f(r['time_ratio_median'])} / {_f(r['time_ratio_max'])} | {r['happened']} / "
            f"{r['reacted']} | {figs} | **{r['status']}** | `{r['rerun']}` |")
    return "\n".join(lines) + "\n"


def run(args: argparse.Namespace) -> int:
    """Run `dockpilot faults`; exit 0 when every row passed, 1 otherwise, 2 on bad input."""
    if args.runs is not None and args.runs < 1:
        raise UsageError(f"--runs={args.runs}: expected an integer >= 1")
    if args.seed < 0:
        raise UsageError(f"--seed={args.seed}: expected an integer >= 0")
    if not 1.0 <= args.max_time <= 3600.0:
        raise UsageError(f"--max-time={args.max_time}: expected seconds in [1, 3600]")
    rows, pending = select_rows(args.rows)
    if args.wire != "all":
        rows = [r for r in rows if r.wire == args.wire]
        pending = [k for k in pending if k.startswith("7") == (args.wire == "mavlink")]
    spec = ExecutorSpec.from_args(args)
    if args.scenario:
        from firmware_sim.scenario import load_scenario

        load_scenario(args.scenario)  # ScenarioError (exit 2) before any run
    if args.report and not Path(args.report).resolve().parent.is_dir():
        raise UsageError(f"--report={args.report!r}: its folder does not exist; expected a "
                         "writable FILE.md path")
    result = run_campaign(rows, args.runs, args.reduced, args.seed, args.max_time, spec,
                          progress=not args.json, scenario_path=args.scenario,
                          pending_keys=tuple(pending))
    if args.report:
        try:
            with open(args.report, "w", encoding="utf-8") as fh:
                fh.write(format_markdown(result))
        except OSError as exc:
            raise UsageError(f"--report={args.report!r}: cannot write ({exc.strerror})") from None
    if args.json:
        print(json.dumps(result, default=str))
    else:
        print(format_table(result))
        if args.report:
            print(f"  wrote {args.report}", file=sys.stderr)
    return 0 if result["passed"] else 1
