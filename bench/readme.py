"""Refresh README.md's Performance section from bench/results.json: python -m bench.readme.

The section is rewritten between the "## Performance" heading and the next "## " heading: how
the suite measures, the machine and library versions of the report, the table, and the rows
that miss their target.
"""

from __future__ import annotations

import json
import sys
import textwrap
from pathlib import Path
from typing import Any

from bench.suite import BASELINES, RESULTS_PATH, format_table

README_PATH = Path(__file__).resolve().parents[1] / "README.md"
HEADING = "## Performance\n"

_INTRO = """\
`make bench` runs `python -m bench`: one table with every figure next to a baseline
measured in the same process and run, their ratio, the target and the verdict, and a report in
`bench/results.json` (`machine`, `versions`, `results`: rows of name, figure, unit, baseline,
ratio, target, meets). `make bench-quick` (`python -m bench --quick`, under a minute) gives the
same rows from shorter runs (noisier); `python -m bench --only can,tick` runs some modules, and
`python -m bench.readme` rewrites this section from `bench/results.json`. Figure and baseline
are measured in alternating rounds and reported as medians of the repeats, so a change of the
machine's load hits both (the SIL tick's baseline runs inside the run, a block every 100
ticks); compute figures are CPU time of the thread (time other processes hold the core does
not count), the real-time loop rows are wall time. To compare two versions of the hot path on
a busy machine, `python -m bench.opcodes --vehicle diffdrive|ackermann` counts the Python
opcodes per lockstep tick by module, and `bench/callgrind_tick.sh diffdrive|ackermann` the
machine instructions per tick (valgrind), both the same under any load. How and why:
[docs/performance.md](docs/performance.md).
"""

_MISSING = (
    "The SIL tick and controller step rows measure the controller of this tree: about half of a "
    "lockstep tick is the controller step, the rest the emulator, the CAN link both ways and "
    "the runner. The real-time rows also depend on what other processes on the machine did at "
    "that moment: on a shared VM, lateness and misses differ from one run to the next by more "
    "than the target margins.")


def render(doc: dict[str, Any]) -> str:
    """The body of the Performance section for report `doc` (results.json contents)."""
    m, v, rows = doc["machine"], doc["versions"], doc["results"]
    when = doc.get("run", {}).get("utc", "date not recorded")
    quick = " --quick" if doc.get("run", {}).get("quick") else ""
    versions = ", ".join(f"{k} {val}" for k, val in v.items())
    before, after = m["load_average_before"][0], m["load_average_after"][0]
    machine = (f"The last run (`python -m bench{quick}`, {when}). **Absolute figures are this "
               f"machine's**: {m['cpu']}, {m['cores']} cores, {m['os']}; {versions}; "
               f"scheduling: {m['sched_fifo']}. ")
    if before > 0.5 * m["cores"]:  # after: the suite's own 2-worker sweep raises it
        machine += (f"The machine was shared and loaded while it ran: load average {before} "
                    f"before and {after} after (`uptime`) on {m['cores']} cores, other jobs "
                    "running at the same time.")
    else:
        machine += (f"Load average {before} before and {after} after (the suite's own "
                    "sweep rows raise it).")
    missing = [r["name"] for r in rows if r["meets"] is False]
    verdict = ("Rows that do not meet their target yet: " + "; ".join(missing) + ". " + _MISSING
               if missing else "Every row meets its target.")
    return "\n\n".join([_INTRO.rstrip(), _fill("Baselines: " + "; ".join(BASELINES) + "."),
                        _fill(machine), format_table(rows), _fill(verdict)]) + "\n"


def _fill(text: str) -> str:
    return textwrap.fill(text, 96, break_on_hyphens=False, break_long_words=False)


def update(readme: str, doc: dict[str, Any]) -> str:
    """`readme` with its Performance section replaced by render(doc)."""
    start = readme.index(HEADING) + len(HEADING)
    end = readme.find("\n## ", start)
    end = len(readme) if end < 0 else end + 1
    return readme[:start] + "\n" + render(doc) + "\n" + readme[end:]


def main() -> int:
    """Rewrite README.md's Performance section from bench/results.json."""
    try:
        doc = json.loads(RESULTS_PATH.read_text())
    except (OSError, ValueError) as exc:
        print(f"python -m bench.readme: {RESULTS_PATH}: {exc}; run `make bench` first",
              file=sys.stderr)
        return 2
    README_PATH.write_text(update(README_PATH.read_text(), doc))
    print(f"updated {README_PATH}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
