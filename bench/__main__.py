"""Run every benchmark module in bench/ (python -m bench)."""

from __future__ import annotations

import importlib
import pkgutil
import sys
from pathlib import Path


def main() -> int:
    """Run each `bench/bench_*.py` module's main(); return non-zero if any fails."""
    names = sorted(m.name for m in pkgutil.iter_modules([str(Path(__file__).parent)])
                   if m.name.startswith("bench_"))
    if not names:
        print("no benchmarks yet")
        return 0
    status = 0
    for name in names:
        print(f"== {name}")
        status |= int(importlib.import_module(f"bench.{name}").main() or 0)
    return status


if __name__ == "__main__":
    sys.exit(main())
