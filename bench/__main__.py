"""python -m bench [--quick] [--only NAMES]: one table of figures vs in-run baselines.

Runs every bench/bench_NAME.py module's results(quick), prints the table (figure, baseline
measured in the same run, ratio, target, verdict) and writes bench/results.json.
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

from bench import suite


def main(argv: list[str] | None = None) -> int:
    """Run the suite; 0 if it ran (a missed target is a figure to read, not a crash)."""
    ap = argparse.ArgumentParser(prog="python -m bench", description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true",
                    help="short runs (under a minute): the same rows, noisier figures")
    ap.add_argument("--only", default=None,
                    help=f"comma-separated modules to run, of {','.join(suite.available())}")
    ap.add_argument("--json", type=Path, default=suite.RESULTS_PATH,
                    help="where to write the report (default bench/results.json)")
    args = ap.parse_args(argv)
    only = [s.strip() for s in args.only.split(",") if s.strip()] if args.only else None
    load_before = os.getloadavg()
    try:
        rows = suite.collect(args.quick, only)
    except ValueError as exc:
        print(f"python -m bench: {exc}", file=sys.stderr)
        return 2
    doc = suite.report(rows, load_before, args.quick)
    suite.write(doc, args.json)
    m = doc["machine"]
    print(suite.format_table(rows))
    print("\nbaselines: " + "; ".join(suite.BASELINES))
    print(f"machine: {m['cpu']}, {m['cores']} cores, {m['os']}; load average "
          f"{m['load_average_before'][0]} before, {m['load_average_after'][0]} after; "
          f"{m['sched_fifo']}")
    print(f"report: {args.json}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
