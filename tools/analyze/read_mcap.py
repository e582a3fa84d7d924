"""dockpilot MCAP run log -> LogData: /tick as columns ("est.x_m", "phase", ...), events, config."""

from __future__ import annotations

import json
from typing import Any

import numpy as np

from tools.analyze.model import AnalyzeError, LogData
from tools.log_reader import LogFormatError, iter_payloads, message_counts

OWN_TOPICS = ("/config", "/tick", "/event")
PROGRESS_EVERY = 8192
"""Messages between two progress-bar updates (keeps the bar's cost out of the loop)."""


def _paths(first: dict[str, Any]) -> list[tuple[str, str | None]]:
    """Column paths of a /tick record: (key, None) for scalars, (group, key) one level down."""
    out: list[tuple[str, str | None]] = []
    for k, v in first.items():
        if isinstance(v, dict):
            out.extend((k, kk) for kk, vv in v.items() if not isinstance(vv, dict | list))
        elif not isinstance(v, list):
            out.append((k, None))
    return out


def _column(records: list[dict[str, Any]], key: str, sub: str | None) -> np.ndarray:
    """One column of the records (missing -> NaN/None); strings become an object array."""
    try:
        values = [r[key] for r in records] if sub is None else [r[key][sub] for r in records]
    except (KeyError, TypeError):
        values = [r.get(key) if sub is None else (r.get(key) or {}).get(sub) for r in records]
    probe = next((v for v in values if v is not None), None)
    if isinstance(probe, str):
        return np.array(values, dtype=object)
    try:
        return np.array(values, dtype=float)
    except (TypeError, ValueError):
        return np.array(values, dtype=object)


def tick_columns(records: list[dict[str, Any]]) -> dict[str, np.ndarray]:
    """/tick records -> {"t_s": ..., "phase": ..., "est.x_m": ..., ...}."""
    if not records:
        return {"t_s": np.zeros(0)}
    return {(k if s is None else f"{k}.{s}"): _column(records, k, s) for k, s in _paths(records[0])}


def read_mcap(path: str, *, progress: bool = False, allow_truncated: bool = False) -> LogData:
    """Read a dockpilot MCAP log (JSON channels); AnalyzeError if it is not one."""
    from tqdm import tqdm

    counts = message_counts(path)
    total = sum(counts.get(t, 0) for t in OWN_TOPICS) if counts else None
    data = LogData(path=path, kind="mcap")
    ticks: list[dict[str, Any]] = []
    others: dict[str, list[dict[str, Any]]] = {}
    loads = json.loads
    n = 0

    def truncated(count: int, detail: str) -> None:
        data.truncated = f"truncated after {count} messages ({detail})"

    bar = tqdm(total=total, unit="msg", unit_scale=True, desc=path, disable=not progress,
               leave=False)
    try:
        for topic, _log_time, payload in iter_payloads(
                path, OWN_TOPICS, allow_truncated=allow_truncated, on_truncated=truncated):
            if topic == "/tick":
                ticks.append(loads(payload))
            else:
                others.setdefault(topic, []).append(loads(payload))
            n += 1
            if n % PROGRESS_EVERY == 0:
                bar.update(PROGRESS_EVERY)
    except LogFormatError as exc:
        raise AnalyzeError(str(exc)) from None
    except (ValueError, UnicodeDecodeError) as exc:
        raise AnalyzeError(f"{path}: a message is not valid JSON ({exc})") from None
    finally:
        bar.close()
    if "/config" not in others and not ticks:
        raise AnalyzeError(f"{path}: MCAP file has no dockpilot channels (/config, /tick)")
    data.messages = n
    data.config = (others.get("/config") or [{}])[0]
    data.events = others.get("/event", [])
    data.channels["tick"] = tick_columns(ticks)
    return data
