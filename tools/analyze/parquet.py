"""`--convert parquet`: one Parquet table per channel (pyarrow), for pandas/polars users."""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from tools.analyze.model import LogData


def _safe(name: str) -> str:
    return re.sub(r"[^A-Za-z0-9_.-]+", "_", name).strip("_") or "channel"


def _array(v: np.ndarray) -> pa.Array:
    if v.dtype == object:
        return pa.array([None if x is None else str(x) for x in v], type=pa.string())
    return pa.array(v)


def write_parquet(data: LogData, out_dir: str | Path) -> list[Path]:
    """Write every channel of data (and the events) as out_dir/<channel>.parquet."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    written = []
    meta = {b"dockpilot.log": data.path.encode(), b"dockpilot.format": data.kind.encode(),
            b"dockpilot.config": json.dumps(data.config, default=str).encode()}
    for name, cols in data.channels.items():
        table = pa.table({k: _array(v) for k, v in cols.items()}).replace_schema_metadata(meta)
        path = out / f"{_safe(name)}.parquet"
        pq.write_table(table, path)
        written.append(path)
    if data.events:
        keys = sorted({k for e in data.events for k in e})
        table = pa.table({k: pa.array([None if e.get(k) is None else str(e.get(k))
                                       if k != "t_s" else float(e["t_s"])
                                       for e in data.events]) for k in keys})
        path = out / "event.parquet"
        pq.write_table(table, path)
        written.append(path)
    return written
