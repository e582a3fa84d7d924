"""The run log is valid for other readers: the `mcap` package alone reads every channel, every
JSON message matches its JSON Schema, the foxglove.* schemas are the Foxglove SDK's own and
their protobuf messages decode; log_time == publish_time; chunk and message indexes present.
No dockpilot code reads the file here."""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import time
from pathlib import Path

import foxglove.messages as fox
import jsonschema
import pytest
from mcap.decoder import DecoderFactory as McapDecoderFactory
from mcap.reader import NonSeekingReader, make_reader
from mcap.records import Chunk, Message
from mcap.stream_reader import StreamReader, breakup_chunk
from mcap_protobuf.decoder import DecoderFactory

from tests.tools.analyze_fixtures import sim_run

FOXGLOVE = {"/tf": "FrameTransform", "/pose/estimate": "PoseInFrame",
            "/pose/truth": "PoseInFrame", "/pose/staging": "PoseInFrame",
            "/scene": "SceneUpdate", "/log": "Log"}


class JsonDecoderFactory(McapDecoderFactory):
    """The mcap package's decoder hook for JSON channels (json.loads)."""

    def decoder_for(self, message_encoding: str, schema: object) -> object:
        return json.loads if message_encoding == "json" else None


@pytest.fixture(scope="module")
def run_log(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return sim_run(tmp_path_factory.mktemp("fr"), seed=3)["log"]


def test_every_channel_schema_and_message_is_valid(run_log: Path) -> None:
    with open(run_log, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory(), JsonDecoderFactory()])
        summary = reader.get_summary()
        assert summary is not None and summary.chunk_indexes
        assert all(ci.message_index_offsets for ci in summary.chunk_indexes)  # message indexes
        topics = {c.topic: c for c in summary.channels.values()}
        assert set(topics) == {"/config", "/tick", "/event", *FOXGLOVE}
        validators = {}
        for topic, ch in topics.items():
            schema = summary.schemas[ch.schema_id]
            if topic in FOXGLOVE:
                official = getattr(fox, FOXGLOVE[topic]).get_schema()
                assert (schema.name, schema.encoding) == (official.name, official.encoding)
                assert schema.data == bytes(official.data)  # byte for byte the SDK's schema
                assert ch.message_encoding == "protobuf"
            else:
                assert (schema.encoding, ch.message_encoding) == ("jsonschema", "json")
                doc = json.loads(schema.data)
                jsonschema.Draft202012Validator.check_schema(doc)
                validators[topic] = jsonschema.Draft202012Validator(doc)
        counts: dict[str, int] = {}
        last_tf_child = set()
        for _schema, channel, message, decoded in reader.iter_decoded_messages(
                log_time_order=False):
            counts[channel.topic] = counts.get(channel.topic, 0) + 1
            assert message.publish_time == message.log_time
            if channel.topic in validators:
                record = decoded
                validators[channel.topic].validate(record)
                if "t_s" in record:
                    assert message.log_time == round(record["t_s"] * 1e9)
            else:
                assert type(decoded).__name__ == FOXGLOVE[channel.topic]
                if channel.topic == "/tf":
                    last_tf_child.add(decoded.child_frame_id)
                    assert decoded.parent_frame_id == "dock"
                    stamp = decoded.timestamp.seconds * 10**9 + decoded.timestamp.nanos
                    assert abs(stamp - message.log_time) <= 1
    assert last_tf_child == {"base_link", "base_link_truth"}
    assert counts["/config"] == 1 and counts["/tf"] == 2 * counts["/tick"]
    assert counts["/pose/estimate"] == counts["/pose/truth"] == counts["/tick"]
    assert counts["/scene"] == counts["/pose/staging"] == 1
    assert counts["/log"] >= counts["/event"] >= 1
    # a plain-number field PlotJuggler can plot without a parser plug-in
    assert summary.statistics.message_count == sum(counts.values())


def test_file_cut_short_reads_up_to_its_last_chunk(run_log: Path, tmp_path: Path) -> None:
    with open(run_log, "rb") as f:
        chunks = [r for r in StreamReader(f, emit_chunks=True).records if isinstance(r, Chunk)]
    per_chunk = [sum(isinstance(r, Message) for r in breakup_chunk(c)) for c in chunks]
    with open(run_log, "rb") as f:
        last_start = make_reader(f).get_summary().chunk_indexes[-1].chunk_start_offset
    assert len(chunks) >= 2
    short = tmp_path / "short.mcap"
    short.write_bytes(run_log.read_bytes()[:last_start + 10])  # killed inside the last chunk
    n = 0
    with open(short, "rb") as f, pytest.raises(Exception):  # noqa: B017 - mcap's end-of-data
        for _ in NonSeekingReader(f).iter_messages(log_time_order=False):
            n += 1
    assert n == sum(per_chunk[:-1])  # every complete chunk's messages came back


def test_sigterm_leaves_a_finished_readable_file(tmp_path: Path) -> None:
    log = tmp_path / "rt.mcap"
    proc = subprocess.Popen([sys.executable, "-m", "tools.cli", "sim", "--realtime", "--log",
                             str(log), "--plot", "none", "--max-time", "30"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 60
    while not log.exists() or log.stat().st_size < 1:
        assert time.monotonic() < deadline and proc.poll() is None
        time.sleep(0.1)
    time.sleep(1.5)
    proc.send_signal(signal.SIGTERM)
    _out, err = proc.communicate(timeout=60)
    assert proc.returncode == 130 and "interrupted" in err and "Traceback" not in err
    with open(log, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()  # the footer and summary were written
        ticks = sum(1 for _ in reader.iter_messages(topics=["/tick"]))
    assert summary is not None and summary.statistics.message_count > 0 and ticks > 10
