"""Collect every benchmark module's rows into one table and bench/results.json.

Each module `bench/bench_NAME.py` exposes `results(quick: bool) -> list[dict]` (rows as built
by bench.timing). `collect` runs the selected modules, `report` adds the machine and the
library versions, `format_table` prints the one table: figure, baseline, ratio, target,
verdict.
"""

from __future__ import annotations

import datetime
import importlib
import json
import os
import platform
import sys
from collections.abc import Sequence
from importlib import metadata
from pathlib import Path
from typing import Any

from tqdm import tqdm

from bench.timing import Row

MODULES = ("can", "tick", "loop", "sweep")
"""Benchmark modules run first, in this order (bench/bench_NAME.py); a missing one is left out.
Any other bench_NAME.py that exposes results() runs after them, by name."""
RESULTS_PATH = Path(__file__).resolve().parent / "results.json"
"""Where `python -m bench` writes its report."""
PACKAGES = ("numpy", "filterpy", "cantools", "python-can", "pymavlink", "bitstruct")
"""Libraries whose versions the report records (Python's own is added)."""


def available() -> list[str]:
    """Names of the suite's modules: MODULES that exist, then other bench_NAME.py with results()."""
    here = Path(__file__).resolve().parent
    found = sorted(p.stem[len("bench_"):] for p in here.glob("bench_*.py"))
    others = [n for n in found if n not in MODULES and _has_results(n)]
    return [m for m in MODULES if m in found] + others


def _has_results(name: str) -> bool:
    """True if bench/bench_NAME.py imports and exposes results() (a script-only module: no)."""
    try:
        module = importlib.import_module(f"bench.bench_{name}")
    except ImportError as exc:
        print(f"python -m bench: bench_{name} left out: {exc}", file=sys.stderr)
        return False
    return callable(getattr(module, "results", None))


def collect(quick: bool, only: Sequence[str] | None = None) -> list[Row]:
    """Rows of every available module (or those in `only`), in MODULES order."""
    names = available()
    if only is not None:
        unknown = sorted(set(only) - set(names))
        if unknown:
            raise ValueError(f"--only {','.join(unknown)}: expected names from "
                             f"{','.join(names)}")
        names = [n for n in names if n in only]
    rows: list[Row] = []
    bar = tqdm(names, desc="bench", unit="module", file=sys.stderr,
               disable=not sys.stderr.isatty())
    for name in bar:
        bar.set_postfix_str(name)
        module = importlib.import_module(f"bench.bench_{name}")
        rows.extend(module.results(quick))
    return rows


def _cpu_model() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def machine(load_before: tuple[float, float, float]) -> dict[str, Any]:
    """The machine that ran the suite: CPU, cores, OS, load average before and after."""
    from controller.realtime import request_sched_fifo, restore_scheduler

    probe = request_sched_fifo(10)
    restore_scheduler(probe)
    return {"cpu": _cpu_model(), "cores": os.cpu_count(), "os": platform.platform(),
            "load_average_before": [round(x, 2) for x in load_before],
            "load_average_after": [round(x, 2) for x in os.getloadavg()],
            "sched_fifo": probe.message}


def versions() -> dict[str, str]:
    """Python and library versions."""
    out = {"python": platform.python_version()}
    for pkg in PACKAGES:
        try:
            out[pkg] = metadata.version(pkg)
        except metadata.PackageNotFoundError:
            out[pkg] = "not installed"
    return out


def report(rows: list[Row], load_before: tuple[float, float, float],
           quick: bool) -> dict[str, Any]:
    """The results.json document."""
    return {"machine": machine(load_before), "versions": versions(),
            "run": {"quick": quick, "utc": datetime.datetime.now(datetime.UTC)
                    .strftime("%Y-%m-%dT%H:%M:%SZ")},
            "results": rows}


def write(doc: dict[str, Any], path: Path = RESULTS_PATH) -> None:
    """Write the report as indented JSON (figures rounded to 4 significant digits)."""
    def tidy(x: Any) -> Any:
        return float(f"{x:.4g}") if isinstance(x, float) else x

    out = {**doc, "results": [{k: tidy(v) for k, v in r.items()} for r in doc["results"]]}
    path.write_text(json.dumps(out, indent=1) + "\n")


def _num(x: float | None) -> str:
    if x is None:
        return "-"
    return f"{x:.3g}" if abs(x) < 100 else f"{x:.0f}"


BASELINES = (
    "can rows: raw cantools Message.decode of the same frame",
    "SIL tick, controller step, emulator: one bare filterpy EKF predict+update (8 states, 3 rows)",
    "loop rows: a bare absolute-deadline loop (same runner, clock, scheduling, empty tick)",
    "sweep rows: the same sweep on 1 worker",
)
"""What each group's baseline column is (printed under the table)."""


def format_table(rows: list[Row]) -> str:
    """The one table: name, figure [unit], baseline, ratio, target, verdict (Markdown)."""
    lines = ["| figure | value | baseline | ratio | target | verdict |",
             "|---|---:|---:|---:|---|---|"]
    for r in rows:
        verdict = {True: "meets", False: "MISSES", None: "info"}[r["meets"]]
        unit = f" {r['unit']}" if r["unit"] else ""
        lines.append(f"| {r['name']} | {_num(r['figure'])}{unit} | {_num(r['baseline'])}{unit} | "
                     f"{_num(r['ratio'])} | {r['target'] or '-'} | {verdict} |")
    return "\n".join(lines)
