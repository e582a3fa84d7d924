"""CAN bus log (candump .log, .asc, .blf: what python-can reads) -> LogData decoded with a DBC.

Each DBC message becomes a channel of its signals (physical values); frames whose id is not in
the DBC are counted. A log none of whose frames the DBC knows is refused: the wrong DBC.
"""

from __future__ import annotations

import math
import os
from pathlib import Path

import numpy as np

from tools.analyze.model import AnalyzeError, LogData

CAN_SUFFIXES = (".log", ".asc", ".blf")


def default_dbc() -> Path:
    """The project's DBC (bridge/dbc/dockpilot.dbc)."""
    from bridge.wire import DEFAULT_DBC_PATH

    return Path(DEFAULT_DBC_PATH)


def load_dbc(path: str | Path | None) -> object:
    """cantools database of the DBC at path (default: the project's); AnalyzeError if bad."""
    import cantools

    dbc = Path(path) if path else default_dbc()
    if not dbc.is_file():
        raise AnalyzeError(f"--dbc={str(dbc)!r}: no such file, expected a DBC file")
    try:
        return cantools.database.load_file(str(dbc), database_format="dbc", strict=False)
    except Exception as exc:  # noqa: BLE001 - cantools raises parser-specific errors
        first = str(exc).strip().splitlines()[0][:120] if str(exc).strip() else type(exc).__name__
        first = "".join(ch if ch.isprintable() and ch.isascii() else "?" for ch in first)
        raise AnalyzeError(f"--dbc={str(dbc)!r}: not a valid DBC file ({first})") from None


def read_can(path: str, *, dbc: str | None = None, progress: bool = False,
             allow_truncated: bool = False) -> LogData:
    """Read and decode a CAN log with the DBC; AnalyzeError on a bad file or a DBC mismatch."""
    import can
    from tqdm import tqdm

    db = load_dbc(dbc)
    if os.path.getsize(path) == 0:
        raise AnalyzeError(f"{path}: empty file, expected a CAN log")
    by_id = {m.frame_id: m for m in db.messages}
    rows: dict[str, list[dict[str, float]]] = {}
    unknown: dict[str, int] = {}
    errors = 0
    n = 0
    bar = tqdm(unit="frame", unit_scale=True, desc=path, disable=not progress, leave=False)
    try:
        for msg in can.LogReader(path):
            n += 1
            if n % 4096 == 0:
                bar.update(4096)
            spec = by_id.get(msg.arbitration_id)
            if spec is None:
                key = f"0x{msg.arbitration_id:X}"
                unknown[key] = unknown.get(key, 0) + 1
                continue
            try:
                sig = spec.decode(bytes(msg.data), decode_choices=False)
            except Exception:  # noqa: BLE001 - a frame the DBC cannot decode is counted
                errors += 1
                continue
            rec = {k: float(v) for k, v in sig.items() if isinstance(v, int | float)}
            rec["t_s"] = float(msg.timestamp)
            rows.setdefault(spec.name, []).append(rec)
    except Exception as exc:  # noqa: BLE001 - python-can's readers raise many kinds
        text = str(exc).strip().splitlines()[0][:160] if str(exc).strip() else ""
        raise AnalyzeError(f"{path}: not a readable CAN log ({type(exc).__name__}"
                           f"{': ' + text if text else ''})") from None
    finally:
        bar.close()
    if n == 0:
        raise AnalyzeError(f"{path}: no CAN frame could be read (expected candump .log, .asc "
                           "or .blf)")
    if not rows:
        raise AnalyzeError(f"{path}: the DBC does not match: none of the {n} frames (ids "
                           f"{', '.join(sorted(unknown)[:5])}) is defined in it")
    data = LogData(path=path, kind="can", messages=n)
    t0 = min(r[0]["t_s"] for r in rows.values())
    for name, recs in rows.items():
        cols = {k: np.array([r.get(k, math.nan) for r in recs], dtype=float) for k in recs[0]}
        cols["t_s"] = cols["t_s"] - t0
        data.channels[name] = cols
    units = {m.name: {sg.name: sg.unit or "" for sg in m.signals} for m in db.messages
             if m.name in rows}
    data.config = {"frames": n, "unknown_ids": unknown, "decode_errors": errors,
                   "units": units}
    return data
