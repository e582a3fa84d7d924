"""Run log reader: dockpilot's JSON channels of an MCAP file, tolerant of a file cut short.

A finished file is read through its chunk index (only the chunks that hold the wanted topics).
A file without a summary (the writer was killed) is read linearly up to its last complete
record; `read_log(..., allow_truncated=False)` then raises TruncatedLog naming how far it got,
and with allow_truncated=True returns what was read.
"""

from __future__ import annotations

import json
import struct
from collections.abc import Callable, Iterable, Iterator
from pathlib import Path
from typing import Any

from mcap.data_stream import ReadDataStream
from mcap.reader import NonSeekingReader, make_reader
from mcap.records import Channel, Chunk, Message

MCAP_MAGIC = b"\x89MCAP0\r\n"


class LogFormatError(ValueError):
    """The file is not a readable log (wrong magic, empty, corrupt): one line for the user."""


class TruncatedLog(LogFormatError):
    """The file was cut short (no summary, or a record ends early): `messages` were read."""

    def __init__(self, path: str | Path, messages: int, detail: str) -> None:
        super().__init__(f"{path}: MCAP file is truncated or corrupt after {messages} messages "
                         f"({detail}); --partial analyses what was read")
        self.messages = messages


def check_magic(path: str | Path) -> None:
    """LogFormatError unless path starts with the MCAP magic bytes."""
    with open(path, "rb") as f:
        head = f.read(len(MCAP_MAGIC))
    if not head:
        raise LogFormatError(f"{path}: empty file, expected an MCAP log")
    if head != MCAP_MAGIC:
        raise LogFormatError(f"{path}: not an MCAP file (magic {head[:8]!r}, expected "
                             f"{MCAP_MAGIC!r})")


def message_counts(path: str | Path) -> dict[str, int] | None:
    """{topic: message count} from the summary section, None if the file has none."""
    try:
        with open(path, "rb") as f:
            summary = make_reader(f).get_summary()
    except Exception:  # noqa: BLE001 - a truncated file has no readable footer
        return None
    if summary is None or summary.statistics is None:
        return None
    counts = summary.statistics.channel_message_counts
    return {c.topic: counts.get(cid, 0) for cid, c in summary.channels.items()}


def iter_messages(
    path: str | Path,
    topics: Iterable[str] | None = None,
    *,
    allow_truncated: bool = False,
    on_truncated: Callable[[int, str], None] | None = None,
) -> Iterator[tuple[Channel, Message]]:
    """(channel, message) in write order; TruncatedLog if the file was cut short.

    allow_truncated=True stops quietly at the last complete record (on_truncated(n, detail) is
    called with the number of messages read and what went wrong).
    """
    check_magic(path)
    wanted = list(topics) if topics is not None else None
    finished = message_counts(path) is not None
    n = 0
    with open(path, "rb") as f:
        try:
            if finished:
                it = make_reader(f).iter_messages(topics=wanted, log_time_order=False)
            else:
                it = NonSeekingReader(f).iter_messages(topics=wanted, log_time_order=False)
            for _schema, channel, message in it:
                n += 1
                yield channel, message
        except Exception as exc:  # noqa: BLE001 - any parse error means a damaged file
            detail = f"{type(exc).__name__}: {exc}".strip().splitlines()[0][:160]
            if not allow_truncated:
                raise TruncatedLog(path, n, detail) from None
            if on_truncated is not None:
                on_truncated(n, detail)
            return
    if not finished:
        if not allow_truncated:
            raise TruncatedLog(path, n, "no summary section: the writer did not finish")
        if on_truncated is not None:
            on_truncated(n, "no summary section")


_MESSAGE_OPCODE = 0x05
_RECORD_HEAD = struct.Struct("<BQ")  # opcode, record length
_MESSAGE_HEAD = struct.Struct("<HIQQ")  # channel id, sequence, log_time, publish_time


def _decompress(chunk: Chunk) -> bytes:
    """A chunk's records, uncompressed (zstd, lz4 or none, as the mcap package reads them)."""
    if chunk.compression == "zstd":
        import zstandard

        return zstandard.decompress(chunk.data, chunk.uncompressed_size)
    if chunk.compression == "lz4":
        import lz4.frame

        return lz4.frame.decompress(chunk.data)
    if chunk.compression:
        raise LogFormatError(f"unsupported chunk compression {chunk.compression!r}")
    return chunk.data


def _chunk_payloads(data: bytes, wanted: dict[int, str]) -> Iterator[tuple[str, int, bytes]]:
    """(topic, log_time_ns, payload) of the wanted channels' messages in one chunk's records."""
    pos, end = 0, len(data)
    head, msg = _RECORD_HEAD.unpack_from, _MESSAGE_HEAD.unpack_from
    while pos < end:
        opcode, length = head(data, pos)
        body = pos + 9
        pos = body + length
        if opcode == _MESSAGE_OPCODE:
            channel_id, _seq, log_time, _pub = msg(data, body)
            topic = wanted.get(channel_id)
            if topic is not None:
                yield topic, log_time, data[body + 22:pos]
    if pos != end:
        raise LogFormatError(f"a chunk record overruns its chunk by {pos - end} bytes")


def iter_payloads(
    path: str | Path, topics: Iterable[str], *, allow_truncated: bool = False,
    on_truncated: Callable[[int, str], None] | None = None,
) -> Iterator[tuple[str, int, bytes]]:
    """(topic, log_time_ns, payload) of the topics in write order: the fast path for analysis.

    A finished file is read through its chunk index, each chunk decompressed once and only
    the wanted messages sliced out (no record objects); a file without a summary falls back to
    iter_messages (same errors and allow_truncated behaviour).
    """
    wanted_topics = set(topics)
    check_magic(path)
    try:
        with open(path, "rb") as f:
            summary = make_reader(f).get_summary()
    except Exception:  # noqa: BLE001 - no readable footer: cut short
        summary = None
    if summary is None or not summary.chunk_indexes:
        for channel, message in iter_messages(path, wanted_topics, allow_truncated=allow_truncated,
                                              on_truncated=on_truncated):
            yield channel.topic, message.log_time, message.data
        return
    wanted = {cid: c.topic for cid, c in summary.channels.items() if c.topic in wanted_topics}
    n = 0
    with open(path, "rb") as f:
        try:
            for ci in sorted(summary.chunk_indexes, key=lambda c: c.chunk_start_offset):
                if not wanted.keys() & ci.message_index_offsets.keys():
                    continue
                f.seek(ci.chunk_start_offset + 1 + 8)
                for item in _chunk_payloads(_decompress(Chunk.read(ReadDataStream(f))), wanted):
                    n += 1
                    yield item
        except Exception as exc:  # noqa: BLE001 - any parse error means a damaged file
            detail = f"{type(exc).__name__}: {exc}".strip().splitlines()[0][:160]
            if not allow_truncated:
                raise TruncatedLog(path, n, detail) from None
            if on_truncated is not None:
                on_truncated(n, detail)


def read_log(
    path: str | Path, topics: Iterable[str] | None = None, *, allow_truncated: bool = False
) -> dict[str, list[dict]]:
    """Read an MCAP log's JSON channels: {topic: [record, ...]} in write order (topics filters)."""
    out: dict[str, list[dict]] = {}
    for channel, message in iter_messages(path, topics, allow_truncated=allow_truncated):
        if channel.message_encoding == "json":
            out.setdefault(channel.topic, []).append(json.loads(message.data))
    return out


def read_schemas(path: str | Path) -> dict[str, dict[str, Any]]:
    """JSON Schemas of dockpilot's JSON channels: {topic: schema dict} (foxglove.* excluded)."""
    with open(path, "rb") as f:
        summary = make_reader(f).get_summary()
    if summary is None:
        raise ValueError(f"path={str(path)!r}: MCAP file has no summary section")
    out: dict[str, dict[str, Any]] = {}
    for channel in summary.channels.values():
        schema = summary.schemas[channel.schema_id]
        if schema.name.startswith("foxglove."):
            continue
        if schema.encoding != "jsonschema" or channel.message_encoding != "json":
            raise ValueError(f"topic {channel.topic!r}: expected jsonschema/json, got "
                             f"{schema.encoding!r}/{channel.message_encoding!r}")
        out[channel.topic] = json.loads(schema.data)
    return out
