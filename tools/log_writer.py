"""Run log writer: MCAP through the Foxglove SDK, on a background thread; put() never blocks.

Channels: dockpilot's own JSON channels (`/config` once, `/tick` per control tick, `/event`),
each with a JSON Schema inferred from its first record, plus Foxglove's well-known protobuf
channels derived from them (tools.log_schemas: /tf, /pose/*, /scene, /log). log_time and
publish_time are the record's `t_s` (the run clock), chunked with message and chunk indexes.
The same channels can be served live on Foxglove's WebSocket protocol (`live_port`); the SDK
writes every message to the file and to the viewers that subscribed. Why the SDK and not the
`mcap` package: docs/analyze.md (measured logging cost).

JSON has no NaN or infinity: non-finite floats are written as null. Dataclasses become
objects, enums their value, numpy values plain numbers and lists, tuples lists. Records must
not be mutated after put() (pass a fresh dict).
"""

from __future__ import annotations

import dataclasses
import enum
import json
import math
import queue
import threading
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import foxglove
from foxglove import channels as fox_channels
from foxglove.mcap import MCAPCompression, MCAPWriteOptions

from tools import log_schemas

try:  # numpy is a project dependency, but keep the log usable without it
    import numpy as np
except ImportError:  # pragma: no cover
    np = None  # type: ignore[assignment]

CONFIG_TOPIC = "/config"
TICK_TOPIC = "/tick"
EVENT_TOPIC = "/event"
TOPIC_DESCRIPTIONS = {
    CONFIG_TOPIC: "run configuration (written once)",
    TICK_TOPIC: "one record per control tick: time, estimate, truth, command, phase, loop timing",
    EVENT_TOPIC: "mission events: phase changes, retries, faults",
}
PROFILE = "dockpilot"
CHUNK_SIZE_BYTES = 512 * 1024
"""Target uncompressed chunk size: a file cut short by a crash loses at most about this much."""
_COMPRESSION = {"zstd": MCAPCompression.Zstd, "lz4": MCAPCompression.Lz4, "none": None}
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


def json_schema_for(topic: str, data: Any) -> foxglove.Schema:
    """The channel schema of a dockpilot JSON topic, inferred from its first record."""
    schema = infer_schema(data)
    schema["title"] = topic
    if topic in TOPIC_DESCRIPTIONS:
        schema["description"] = TOPIC_DESCRIPTIONS[topic]
    schema["$schema"] = "https://json-schema.org/draft/2020-12/schema"
    return foxglove.Schema(name="dockpilot" + topic.replace("/", "."), encoding="jsonschema",
                           data=json.dumps(schema).encode())


class McapLogWriter:
    """Run log written by a background thread; put() enqueues and never blocks.

    path: MCAP output file (None: live view only); config: the run configuration (on /config);
    queue_size: records buffered before put() starts dropping (counted in `dropped`);
    live_port: also serve the channels on Foxglove's WebSocket protocol on 127.0.0.1:live_port
    (0 = a free port, see `live_port` after start); foxglove_channels: derive the foxglove.*
    channels from the records (off only for synthetic benchmark logs).
    """

    def __init__(
        self,
        path: str | Path | None,
        config: Mapping[str, Any],
        *,
        queue_size: int = 16384,
        compression: str = "zstd",
        live_port: int | None = None,
        foxglove_channels: bool = True,
    ) -> None:
        if not (isinstance(queue_size, int) and queue_size >= 1):
            raise ValueError(f"queue_size={queue_size!r}: expected an integer >= 1")
        if compression not in _COMPRESSION:
            raise ValueError(f"compression={compression!r}: expected one of {sorted(_COMPRESSION)}")
        if live_port is not None and not (isinstance(live_port, int) and 0 <= live_port < 65536):
            raise ValueError(f"live_port={live_port!r}: expected a TCP port 0..65535")
        config_record = to_jsonable(dict(config))  # fail early on an unloggable config
        self._context = foxglove.Context()
        self.path = Path(path) if path is not None else None
        self._mcap = None
        if self.path is not None:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            options = MCAPWriteOptions(compression=_COMPRESSION[compression], profile=PROFILE,
                                       chunk_size=CHUNK_SIZE_BYTES, compression_threads=0)
            self._mcap = foxglove.open_mcap(self.path, allow_overwrite=True,
                                            context=self._context, writer_options=options)
        self._server = None
        self.live_port: int | None = None
        """TCP port of the live Foxglove WebSocket server (None when not serving)."""
        if live_port is not None:
            try:
                self._server = foxglove.start_server(name="dockpilot", host="127.0.0.1",
                                                     port=live_port, context=self._context)
            except Exception as exc:  # noqa: BLE001 - e.g. the port is taken
                if self._mcap is not None:
                    self._mcap.close()
                raise ValueError(f"live_port={live_port}: cannot serve Foxglove on 127.0.0.1 "
                                 f"({exc})") from None
            self.live_port = self._server.port
        self._foxglove = foxglove_channels
        self._queue: queue.Queue[Any] = queue.Queue(maxsize=queue_size)
        self._channels: dict[str, Any] = {}
        self._last_time_ns = 0
        self._last_fault = ""
        self._drop_lock = threading.Lock()
        self.dropped = 0
        """Records refused by put() because the queue was full (or the log was closed)."""
        self.written = 0
        self.errors = 0
        """Records the writer thread could not serialise (skipped); see last_error."""
        self.last_error = ""
        self._closed = False
        self._queue.put((CONFIG_TOPIC, config_record, 0.0))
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
            if self._mcap is not None:
                self._mcap.close()
            if self._server is not None:
                self._server.stop()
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

    def _json_channel(self, topic: str, data: Any) -> Any:
        ch = self._channels.get(topic)
        if ch is None:
            ch = foxglove.Channel(topic, schema=json_schema_for(topic, data),
                                  message_encoding="json", context=self._context)
            self._channels[topic] = ch
        return ch

    def _log_foxglove(self, topic: str, message: Any, log_time_ns: int) -> None:
        ch = self._channels.get(topic)
        if ch is None:
            cls = getattr(fox_channels, type(message).__name__ + "Channel")
            ch = cls(topic, context=self._context)
            self._channels[topic] = ch
        ch.log(message, log_time=log_time_ns)

    def _write_one(self, topic: str, record: Any, log_time_s: float | None) -> None:
        data = to_jsonable(record)
        payload = json.dumps(data, separators=(",", ":"), allow_nan=False).encode()
        t = log_time_s
        if t is None and isinstance(data, dict):
            t = data.get("t_s")
        if isinstance(t, int | float) and not isinstance(t, bool) and math.isfinite(t) and t >= 0:
            self._last_time_ns = int(round(t * 1e9))
        ns = self._last_time_ns
        self._json_channel(topic, data).log(payload, log_time=ns)
        self.written += 1
        if self._foxglove and isinstance(data, dict):
            self._derive(topic, data, ns)

    def _derive(self, topic: str, data: dict[str, Any], ns: int) -> None:
        """Log the foxglove.* messages a dockpilot record implies (same log time)."""
        t_s = ns * 1e-9
        if topic == TICK_TOPIC:
            for fox_topic, msg in log_schemas.tick_messages(data, t_s):
                self._log_foxglove(fox_topic, msg, ns)
            fault = data.get("fault")
            if isinstance(fault, str) and fault != self._last_fault:
                self._log_foxglove(log_schemas.LOG_TOPIC, log_schemas.fault_log(fault, t_s), ns)
                self._last_fault = fault
        elif topic == EVENT_TOPIC:
            self._log_foxglove(log_schemas.LOG_TOPIC, log_schemas.event_log(data, t_s), ns)
        elif topic == CONFIG_TOPIC:
            for fox_topic, msg in log_schemas.config_messages(data, t_s):
                self._log_foxglove(fox_topic, msg, ns)
