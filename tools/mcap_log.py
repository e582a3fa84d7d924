"""Run log as an MCAP file: the public names of the writer and the reader, in one place.

- `McapLogWriter` (tools.log_writer): put() only enqueues (bounded queue, never blocks: a full
  queue drops the record and counts it); a writer thread serialises and writes through the
  Foxglove SDK, optionally serving the same channels live (Foxglove WebSocket).
- `read_log` / `read_schemas` / `iter_messages` (tools.log_reader): dockpilot's JSON channels
  back, tolerant of a file cut short.
- Foxglove well-known messages built from the records: tools.log_schemas.

Topics written by dockpilot: `/config` (the run configuration, once, first), `/tick` (one
record per control tick), `/event` (mission events), and the foxglove.* channels `/tf`,
`/pose/estimate`, `/pose/truth`, `/pose/staging`, `/scene`, `/log`.
"""

from __future__ import annotations

from tools.log_reader import (
    LogFormatError,
    TruncatedLog,
    iter_messages,
    message_counts,
    read_log,
    read_schemas,
)
from tools.log_writer import (
    CONFIG_TOPIC,
    EVENT_TOPIC,
    TICK_TOPIC,
    TOPIC_DESCRIPTIONS,
    McapLogWriter,
    infer_schema,
    to_jsonable,
)

__all__ = [
    "CONFIG_TOPIC", "EVENT_TOPIC", "TICK_TOPIC", "TOPIC_DESCRIPTIONS", "LogFormatError",
    "McapLogWriter", "TruncatedLog", "infer_schema", "iter_messages", "message_counts",
    "read_log", "read_schemas", "to_jsonable",
]
