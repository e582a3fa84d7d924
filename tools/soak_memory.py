"""The soak's memory readings: a whole-run heap figure that costs nothing per allocation, and
tracemalloc in bounded windows for the precise growth and its allocation sites.

- heap_reading(): after a full gc.collect(), the bytes in pymalloc's allocated blocks (every
  object of <= 512 B; from sys._debugmallocstats) plus the bytes glibc's malloc has handed out
  (mallinfo2 uordblks + hblkhd: larger objects, container storage, numpy buffers), and the
  number of pymalloc blocks (sys.getallocatedblocks). Two readings bracket the whole run at
  the cost of two collections; no hook runs per allocation. They say how much live memory
  grew, not where.
- TraceWindow: tracemalloc on for a bounded stretch only (burn-in, baseline snapshot, end
  snapshot, each after gc.collect()); the growth between the snapshots and its top allocation
  sites (file:line), tracemalloc's own allocations filtered out. Precise and named, but blind
  to anything outside its window, and about 5x as expensive per simulated second while on.
"""

from __future__ import annotations

import ctypes
import gc
import os
import re
import sys
import tempfile
import tracemalloc
from typing import Any, NamedTuple

_PYMALLOC_LINE = re.compile(rb"# bytes in allocated blocks\s*=\s*([\d,]+)")
_IGNORED = (tracemalloc.Filter(False, tracemalloc.__file__),
            tracemalloc.Filter(False, "<frozen importlib._bootstrap>"),
            tracemalloc.Filter(False, "<frozen importlib._bootstrap_external>"),
            tracemalloc.Filter(False, "<unknown>"))


class _MallInfo2(ctypes.Structure):
    """glibc's struct mallinfo2 (malloc.h, glibc >= 2.33): every field a size_t."""

    _fields_ = [(name, ctypes.c_size_t) for name in (
        "arena", "ordblks", "smblks", "hblks", "hblkhd", "usmblks", "fsmblks", "uordblks",
        "fordblks", "keepcost")]


def _load_mallinfo2() -> Any:
    try:
        fn = ctypes.CDLL(None).mallinfo2
    except (OSError, AttributeError):  # not glibc, or glibc < 2.33
        return None
    fn.restype = _MallInfo2
    fn.argtypes = []
    return fn


_MALLINFO2 = _load_mallinfo2()


class HeapReading(NamedTuple):
    """Live heap after gc.collect() at simulated time t_s [s]."""

    t_s: float
    pymalloc_b: int
    malloc_b: int
    blocks: int

    @property
    def total_b(self) -> int:
        """pymalloc blocks plus malloc'd bytes in use [bytes]."""
        return self.pymalloc_b + self.malloc_b


def heap_reading_available() -> bool:
    """True where heap_reading() works (CPython on glibc >= 2.33)."""
    return _MALLINFO2 is not None and hasattr(sys, "_debugmallocstats")


def _pymalloc_bytes() -> int:
    """Bytes in pymalloc's allocated blocks (sys._debugmallocstats writes them to fd 2)."""
    sys.stderr.flush()
    with tempfile.TemporaryFile() as f:
        saved = os.dup(2)
        try:
            os.dup2(f.fileno(), 2)
            sys._debugmallocstats()
        finally:
            os.dup2(saved, 2)
            os.close(saved)
        f.seek(0)
        m = _PYMALLOC_LINE.search(f.read())
    return int(m.group(1).replace(b",", b"")) if m else 0  # no line: pymalloc is off


def heap_reading(t_s: float) -> HeapReading:
    """The live heap now (full collection first); needs heap_reading_available()."""
    gc.collect()
    info = _MALLINFO2()
    return HeapReading(t_s, _pymalloc_bytes(), int(info.uordblks + info.hblkhd),
                       sys.getallocatedblocks())


def _snapshot() -> tracemalloc.Snapshot:
    gc.collect()
    return tracemalloc.take_snapshot().filter_traces(_IGNORED)


class TraceWindow:
    """tracemalloc for one window: start(), baseline() after a burn-in, end() -> figures."""

    def __init__(self, name: str, top_n: int = 5) -> None:
        self.name = name
        self.top_n = top_n
        self._base: tracemalloc.Snapshot | None = None
        self.result: dict[str, Any] | None = None

    def start(self) -> None:
        """Begin tracing (the burn-in: turnover buffers are re-allocated while traced)."""
        tracemalloc.start()

    def baseline(self, t_s: float) -> None:
        """The window's baseline snapshot at simulated time t_s [s]."""
        self._t0 = t_s
        self._base = _snapshot()

    def end(self, t_s: float) -> dict[str, Any]:
        """Stop tracing; the growth since the baseline [bytes, blocks] and its top sites."""
        assert self._base is not None
        stats = _snapshot().compare_to(self._base, "lineno")
        self._base = None
        tracemalloc.stop()
        top = sorted(stats, key=lambda s: -s.size_diff)[:self.top_n]
        self.result = {
            "window": self.name, "t0_s": self._t0, "t1_s": t_s,
            "growth_b": sum(s.size_diff for s in stats),
            "growth_blocks": sum(s.count_diff for s in stats),
            "top_sites": [{"site": f"{s.traceback[0].filename}:{s.traceback[0].lineno}",
                           "growth_b": s.size_diff, "blocks": s.count_diff} for s in top],
        }
        return self.result
