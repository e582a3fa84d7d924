"""python -m bench.opcodes: Python opcodes executed per lockstep SIL tick, by module.

A deterministic measure of work (the same code and seed execute the same opcodes on every
machine and under any load), for comparing two versions of the hot path where the shared
machine's timings blur the difference. One lockstep run of the default scenario (bench.rig,
as bench_tick times it) is traced with `sys.settrace` and opcode events; each opcode counts
for the module whose code executes it. A call into C (numpy, int.to_bytes) is one opcode
here whatever it costs, so read this beside the CPU times of `python -m bench --only tick`.
"""

from __future__ import annotations

import argparse
import collections
import json
import sys
from pathlib import Path
from types import FrameType
from typing import Any

from bench.rig import SilRig
from controller.clock import SimClock
from controller.runner import FixedRateRunner

ROOT = Path(__file__).resolve().parent.parent
"""The repository: files under it are named relative to it, others by their package."""


def _module_of(filename: str) -> str:
    """'controller/ekf.py' for a repository file, 'site-packages/numpy' for a library one."""
    path = Path(filename)
    try:
        return path.resolve().relative_to(ROOT).as_posix()
    except ValueError:
        parts = path.parts
        if "site-packages" in parts:
            i = parts.index("site-packages")
            return "site-packages/" + (parts[i + 1] if i + 1 < len(parts) else "?")
        return "stdlib/" + path.name


def count_opcodes(vehicle: str, seconds: float) -> tuple[int, collections.Counter[str]]:
    """(ticks, opcodes per module) of one lockstep run of `seconds` simulated seconds (or
    until 1 s after docking)."""
    clock = SimClock()
    rig = SilRig(clock, vehicle=vehicle)
    runner = FixedRateRunner(clock, rig.rate_hz, rig.tick)
    counts: collections.Counter[str] = collections.Counter()
    names: dict[str, str] = {}

    def trace(frame: FrameType, event: str, arg: Any) -> Any:
        if event == "call":
            frame.f_trace_opcodes = True
            return trace
        if event == "opcode":
            filename = frame.f_code.co_filename
            name = names.get(filename)
            if name is None:
                name = names[filename] = _module_of(filename)
            counts[name] += 1
        return trace

    try:
        sys.settrace(trace)
        stats = runner.run(duration_s=seconds, stop_when=rig.done)
    finally:
        sys.settrace(None)
        rig.close()
    counts.pop("bench/opcodes.py", None)
    return stats.ticks, counts


def main(argv: list[str] | None = None) -> int:
    """Print opcodes per tick by module (or the JSON of them); 0 on success."""
    ap = argparse.ArgumentParser(prog="python -m bench.opcodes",
                                 description=__doc__.splitlines()[0])
    ap.add_argument("--vehicle", choices=("diffdrive", "ackermann"), default="diffdrive")
    ap.add_argument("--seconds", type=float, default=90.0,
                    help="simulated seconds at most (the run ends 1 s after docking)")
    ap.add_argument("--json", action="store_true", help="print {module: opcodes per tick}")
    args = ap.parse_args(argv)
    if not args.seconds > 0:
        print(f"python -m bench.opcodes: --seconds {args.seconds}: expected > 0",
              file=sys.stderr)
        return 2
    ticks, counts = count_opcodes(args.vehicle, args.seconds)
    per_tick = {name: n / ticks for name, n in counts.most_common()}
    if args.json:
        print(json.dumps({"vehicle": args.vehicle, "ticks": ticks,
                          "total": sum(per_tick.values()), "modules": per_tick}))
        return 0
    packages: collections.Counter[str] = collections.Counter()
    for name, n in per_tick.items():
        packages[name.split("/", 1)[0]] += n
    print(f"{args.vehicle}: {ticks} ticks, {sum(per_tick.values()):,.0f} opcodes per tick")
    for pkg, n in packages.most_common():
        print(f"  {pkg:<14} {n:8,.0f}")
    print("by module:")
    for name, n in per_tick.items():
        if n >= 5:
            print(f"  {name:<36} {n:8,.0f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
