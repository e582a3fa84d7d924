"""Pick the reader for a log path by its content and extension (MCAP, .tlog, CAN log)."""

from __future__ import annotations

from pathlib import Path

from tools.analyze.model import AnalyzeError, LogData
from tools.analyze.read_can import CAN_SUFFIXES, read_can
from tools.analyze.read_mcap import read_mcap
from tools.analyze.read_tlog import read_tlog
from tools.log_reader import MCAP_MAGIC


def log_format(path: str) -> str:
    """"mcap", "tlog" or "can" for path; AnalyzeError if missing or of an unknown format."""
    p = Path(path)
    if not p.exists():
        raise AnalyzeError(f"{path}: no such file")
    if not p.is_file():
        raise AnalyzeError(f"{path}: not a file")
    with open(p, "rb") as f:
        head = f.read(8)
    suffix = p.suffix.lower()
    if head == MCAP_MAGIC or suffix == ".mcap":
        return "mcap"
    if suffix == ".tlog":
        return "tlog"
    if suffix in CAN_SUFFIXES:
        return "can"
    raise AnalyzeError(f"{path}: unknown log format {suffix or '(no extension)'!r}: expected "
                       ".mcap, .tlog, or a CAN log (.log candump, .asc, .blf)")


def load_log(path: str, *, dbc: str | None = None, progress: bool = False,
             allow_truncated: bool = False) -> LogData:
    """Read one log of any supported format; AnalyzeError (one line) on bad input."""
    kind = log_format(path)
    try:
        if kind == "mcap":
            return read_mcap(path, progress=progress, allow_truncated=allow_truncated)
        if kind == "tlog":
            return read_tlog(path, progress=progress, allow_truncated=allow_truncated)
        return read_can(path, dbc=dbc, progress=progress, allow_truncated=allow_truncated)
    except OSError as exc:
        raise AnalyzeError(f"{path}: cannot read ({exc.strerror or exc})") from None
