"""Run log as an MCAP file: JSON-encoded messages on JSON-Schema channels, written off the loop.

`McapLogWriter.put()` only enqueues (bounded queue, never blocks: a full queue drops the record
and counts it); a writer thread serialises and writes. Topics used by dockpilot:

- `/config`: the run configuration, once, first message of the file;
- `/tick`: one record per control tick (time, estimate, ground truth in SIL, command, phase,
  loop timing);
- `/event`: mission events (phase changes, retries, faults).

Each topic's channel gets a JSON Schema inferred from its first record (objects, arrays,
numbers, strings, booleans). JSON has no NaN or infinity: non-finite floats are written as
null. Dataclasses become objects, enums their value (IntEnum -> int), numpy values plain numbers
and lists, tuples lists. Records must not be mutated after put() (pass a fresh dict).
`read_log(path)` returns {topic: [record, ...]} in write order for analysis and tests.
"""

from __future__ import annotations

import dataclasses
import enum
import json
import math
import queue
import threading
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import IO, Any

from mcap.reader import make_reader
from mcap.well_known import MessageEncoding, SchemaEncoding
from mcap.writer import CompressionType, Writer

try:  # numpy is a project dependency, but keep the log usable without it
    import numpy as np
except ImportError:  # pragma: no cover
    np = None  # type: ignore[assignment]

LIBRARY = "dockpilot mcap_log"
CONFIG_TOPIC = "/config"
TICK_TOPIC = "/tick"
EVENT_TOPIC = "/event"
TOPIC_DESCRIPTIONS = {
    CONFIG_TOPIC: "run configuration (written once)",
    TICK_TOPIC: "one record per control tick: time, estimate, truth, command, phase, loop timing",
    EVENT_TOPIC: "mission events: phase changes, retries, faults",
}
_SENTINEL = object()


def to_jsonable(value: Any) -> Any:
    """Convert a record to plain JSON values (non-finite floats -> None); TypeError if unknown."""
    if value is None or isinstance(value, str | bool):
        return value
    if isinstance(value, enum.Enum):
        return to_jsonable(value.value)
    if isinstance(value, int):
        return int(value)
    if isinstance(value, float):
        return float(value) if math.isfinite(value) else None
    if isinstance(value, Mapping):
        return {str(k): to_jsonable(v) for k, v in value.items()}
    if isinstance(value, tuple) and hasattr(value, "_asdict"):  # a NamedTuple record
        return {k: to_jsonable(v) for k, v in value._asdict().items()}
    if isinstance(value, list | tuple):
        return [to_jsonable(v) for v in value]
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return {f.name: to_jsonable(getattr(value, f.name)) for f in dataclasses.fields(value)}
    if np is not None:
        if isinstance(value, np.ndarray):
            return [to_jsonable(v) for v in value.tolist()]
        if isinstance(value, np.generic):
            return to_jsonable(value.item())
    raise TypeError(f"cannot log a value of type {type(value).__name__}: {value!r}")


def infer_schema(value: Any) -> dict[str, Any]:
    """JSON Schema describing a plain JSON value (as produced by to_jsonable)."""
    if isinstance(value, bool):
        return {"type": "boolean"}
    if isinstance(value, int | float):
        return {"type": ["number", "null"]}
    if isinstance(value, str):
        return {"type": "string"}
    if isinstance(value, dict):
        return {"type": "object",
                "properties": {k: infer_schema(v) for k, v in value.items()}}
    if isinstance(value, list):
        out: dict[str, Any] = {"type": "array"}
        if value:
            out["items"] = infer_schema(value[0])
        return out
    return {}  # None: any type


class McapLogWriter:
    """MCAP log written by a background thread; put() enqueues and never blocks.

    path: output file; config: the run configuration (written once on /config);
    queue_size: records buffered before put() starts dropping (counted in `dropped`).
    """

    def __init__(
        self,
        path: str | Path,
        config: Mapping[str, Any],
        *,
        queue_size: int = 16384,
        compression: str = "zstd",
    ) -> None:
        if not (isinstance(queue_size, int) and queue_size >= 1):
            raise ValueError(f"queue_size={queue_size!r}: expected an integer >= 1")
        comp = {"zstd": CompressionType.ZSTD, "lz4": CompressionType.LZ4,
                "none": CompressionType.NONE}
        if compression not in comp:
            raise ValueError(f"compression={compression!r}: expected one of {sorted(comp)}")
        config_record = to_jsonable(dict(config))  # fail early on an unloggable config
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._file: IO[bytes] = open(self.path, "wb")  # noqa: SIM115 - closed in close()
        self._writer = Writer(self._file, compression=comp[compression])
        self._writer.start(profile="", library=LIBRARY)
        self._queue: queue.Queue[Any] = queue.Queue(maxsize=queue_size)
        self._channels: dict[str, int] = {}
        self._sequence: dict[str, int] = {}
        self._last_time_ns = 0
        self._drop_lock = threading.Lock()
        self.dropped = 0
        """Records refused by put() because the queue was full (or the log was closed)."""
        self.written = 0
        self.errors = 0
        """Records the writer thread could not serialise (skipped); see last_error."""
        self.last_error = ""
        self._closed = False
        self._queue.put((CONFIG_TOPIC, config_record, None))
        self._thread = threading.Thread(target=self._run, name="mcap-log-writer", daemon=True)
        self._thread.start()

    # ------------------------------------------------------------------ producer side
    def put(self, topic: str, record: Mapping[str, Any], log_time_s: float | None = None) -> bool:
        """Enqueue a record on topic (never blocks); False if dropped. Time: log_time_s or t_s."""
        if self._closed:
            self._count_drop()
            return False
        try:
            self._queue.put_nowait((topic, record, log_time_s))
        except queue.Full:
            self._count_drop()
            return False
        return True

    def _count_drop(self) -> None:
        with self._drop_lock:
            self.dropped += 1

    @property
    def queued(self) -> int:
        """Records waiting in the queue (approximate)."""
        return self._queue.qsize()

    def close(self) -> dict[str, int]:
        """Flush every queued record, finish the MCAP file; returns written/dropped/errors."""
        if not self._closed:
            self._closed = True
            self._queue.put(_SENTINEL)  # blocking: the writer thread is draining
            self._thread.join()
            self._writer.finish()
            self._file.close()
        return {"written": self.written, "dropped": self.dropped, "errors": self.errors}

    def __enter__(self) -> McapLogWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # ------------------------------------------------------------------ writer thread
    def _run(self) -> None:
        q = self._queue
        while True:
            item = q.get()
            if item is _SENTINEL:
                return
            try:
                self._write_one(*item)
            except Exception as exc:  # noqa: BLE001 - a bad record must not kill the log
                self.errors += 1
                self.last_error = f"{item[0]}: {exc}"

    def _write_one(self, topic: str, record: Any, log_time_s: float | None) -> None:
        data = to_jsonable(record)
        payload = json.dumps(data, separators=(",", ":"), allow_nan=False).encode()
        channel_id = self._channels.get(topic)
        if channel_id is None:
            schema = infer_schema(data)
            schema["title"] = topic
            if topic in TOPIC_DESCRIPTIONS:
                schema["description"] = TOPIC_DESCRIPTIONS[topic]
            schema["$schema"] = "https://json-schema.org/draft/2020-12/schema"
            schema_id = self._writer.register_schema(
                name="dockpilot" + topic.replace("/", "."), encoding=SchemaEncoding.JSONSchema,
                data=json.dumps(schema).encode())
            channel_id = self._writer.register_channel(
                topic=topic, message_encoding=MessageEncoding.JSON, schema_id=schema_id)
            self._channels[topic] = channel_id
            self._sequence[topic] = 0
        t = log_time_s
        if t is None and isinstance(data, dict):
            t = data.get("t_s")
        if isinstance(t, int | float) and not isinstance(t, bool) and math.isfinite(t) and t >= 0:
            self._last_time_ns = int(round(t * 1e9))
        seq = self._sequence[topic]
        self._sequence[topic] = seq + 1
        self._writer.add_message(channel_id=channel_id, log_time=self._last_time_ns,
                                 data=payload, publish_time=self._last_time_ns, sequence=seq)
        self.written += 1


def read_log(path: str | Path, topics: Iterable[str] | None = None) -> dict[str, list[dict]]:
    """Read an MCAP log: {topic: [record, ...]} in write order (topics filters, None = all)."""
    out: dict[str, list[dict]] = {}
    with open(path, "rb") as f:
        reader = make_reader(f)
        for _schema, channel, message in reader.iter_messages(
                topics=list(topics) if topics is not None else None, log_time_order=False):
            out.setdefault(channel.topic, []).append(json.loads(message.data))
    return out


def read_schemas(path: str | Path) -> dict[str, dict[str, Any]]:
    """JSON Schemas of every channel: {topic: schema dict} (also checks the encodings)."""
    with open(path, "rb") as f:
        summary = make_reader(f).get_summary()
    if summary is None:
        raise ValueError(f"path={str(path)!r}: MCAP file has no summary section")
    out: dict[str, dict[str, Any]] = {}
    for channel in summary.channels.values():
        schema = summary.schemas[channel.schema_id]
        if schema.encoding != SchemaEncoding.JSONSchema or channel.message_encoding != "json":
            raise ValueError(f"topic {channel.topic!r}: expected jsonschema/json, got "
                             f"{schema.encoding!r}/{channel.message_encoding!r}")
        out[channel.topic] = json.loads(schema.data)
    return out
