"""CAN codec cost per frame against raw cantools decode of the same frame, in the same run.

Encode + E2E (alive counter and CRC filled in): the controller's commands through
Codec.encode of a typed value, the emulator's sensor frames through the message's Packer.
Decode + E2E: the controller's receive path (bridge.codec.FrameDecoder: E2E check, unpack,
typed value) and the ECU's (firmware_sim Firmware.receive). Target: each <= 1.5x the raw
cantools Message.decode of that frame. Two informative rows show what the table-driven
codec of bridge.fastpack buys over cantools itself: Unpacker vs Message.decode, and
Packer vs Message.encode + e2e.protect.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Callable
from typing import Any

from bench.timing import Row, interleaved, ratio_row
from bridge import e2e
from bridge.codec import Codec, FrameDecoder
from bridge.wire import Wire
from controller.types import STREAMS, AckermannCommand, DiffDriveCommand, DriveMode
from firmware_sim.firmware import Firmware
from firmware_sim.scenario import default_scenario

MAX_RATIO = 1.5
"""Encode+E2E and decode+E2E of a frame: at most this many raw cantools decodes of it."""

SENSOR_VALUES: dict[str, tuple[Any, ...]] = {
    "ODOM": (12.3456, 1234, 54321),
    "IMU": (0.1234, 0.5, -0.25),
    "DOCK_POSE": (-1.234, 0.056, 0.0312, 6, 1, 0.05),
}
"""Sensor frames the emulator sends every tick (or at 15 Hz), values in DBC order."""


def _cantools_decode(wire: Wire, name: str, data: bytes) -> Callable[[], object]:
    msg = wire.db.get_message_by_name(name)
    return lambda: msg.decode(data, decode_choices=False, scaling=True)


def _cycling(frames: list[bytes]) -> Callable[[], bytes]:
    """Returns the 16 frames (counters 0..15) in turn, so the E2E check sees a clean stream."""
    state = [0]

    def nxt() -> bytes:
        i = state[0]
        state[0] = (i + 1) & 15
        return frames[i]

    return nxt


def _command_rows(wire: Wire, codec: Codec, rounds: int, calls: int) -> list[Row]:
    rows = []
    commands = {"DD_CMD": DiffDriveCommand(DriveMode.DRIVE, 0.512, -0.25),
                "ACK_CMD": AckermannCommand(DriveMode.DRIVE, 0.4, 0.12, is_speed=True)}
    for name, cmd in commands.items():
        data = codec.encode(cmd, 3)[1]
        frames = [codec.encode(cmd, c)[1] for c in range(16)]
        fw = Firmware(default_scenario("ackermann" if name == "ACK_CMD" else "diffdrive")
                      .vehicle, wire, 10000)
        arb_id = wire.message(name).arb_id
        frame = _cycling(frames)
        t = interleaved({
            "base": _cantools_decode(wire, name, data),
            "enc": lambda cmd=cmd: codec.encode(cmd, 3),
            "dec": lambda fw=fw, arb_id=arb_id, frame=frame: fw.receive(0, arb_id, frame()),
        }, rounds, calls)
        rows.append(ratio_row(f"can encode+E2E {name} (Codec.encode)", t["enc"], t["base"],
                              "us", MAX_RATIO))
        rows.append(ratio_row(f"can decode+E2E {name} (Firmware.receive)", t["dec"], t["base"],
                              "us", MAX_RATIO))
    return rows


def _sensor_rows(wire: Wire, codec: Codec, rounds: int, calls: int) -> list[Row]:
    rows = []
    for name, values in SENSOR_VALUES.items():
        pack = wire.packer(name)
        assert pack is not None
        data = pack(3, values)
        frames = [pack(c, values) for c in range(16)]
        decoder = FrameDecoder(codec, STREAMS)
        # buckets that keep only the newest value: the link's lists, without their growth
        buckets = tuple(deque(maxlen=1) for _ in STREAMS)
        arb_id = wire.message(name).arb_id
        frame = _cycling(frames)  # type: ignore[arg-type]
        t = interleaved({
            "base": _cantools_decode(wire, name, data),  # type: ignore[arg-type]
            "enc": lambda pack=pack, values=values: pack(3, values),
            "dec": lambda d=decoder, arb_id=arb_id, frame=frame, b=buckets: d.deliver(
                arb_id, frame(), 1.0, b),
        }, rounds, calls)
        assert any(buckets), name  # the frames were accepted and decoded
        rows.append(ratio_row(f"can encode+E2E {name} (Packer)", t["enc"], t["base"], "us",
                              MAX_RATIO))
        rows.append(ratio_row(f"can decode+E2E {name} (FrameDecoder)", t["dec"], t["base"],
                              "us", MAX_RATIO))
    return rows


def _codec_vs_cantools(wire: Wire, rounds: int, calls: int) -> list[Row]:
    """Informative: the table-driven Unpacker / Packer against cantools for ODOM."""
    name, values = "ODOM", SENSOR_VALUES["ODOM"]
    msg = wire.db.get_message_by_name(name)
    arb_id = wire.message(name).arb_id
    pack, unpack = wire.packer(name), wire.unpacker(name)
    assert pack is not None
    data = pack(3, values)
    signals = {"CRC": 0, "Counter": 0,
               **dict(zip([s.name for s in wire.message(name).user_signals], values,
                          strict=True))}

    def cantools_encode() -> bytes:
        raw = msg.encode(signals, scaling=True, padding=False, strict=False)
        return e2e.protect(arb_id, raw, 3)

    assert cantools_encode() == data
    t = interleaved({"ct_dec": lambda: msg.decode(data, decode_choices=False, scaling=True),
                     "unpack": lambda: unpack(data),
                     "ct_enc": cantools_encode,
                     "pack": lambda: pack(3, values)}, rounds, calls)
    return [ratio_row("ODOM Unpacker vs cantools Message.decode", t["unpack"], t["ct_dec"],
                      "us"),
            ratio_row("ODOM Packer+E2E vs cantools Message.encode+E2E", t["pack"], t["ct_enc"],
                      "us")]


def results(quick: bool) -> list[Row]:
    """Per-frame encode/decode rows (see module docstring)."""
    rounds, calls = (41, 100) if quick else (301, 200)
    wire = Wire()
    codec = Codec(wire)
    return (_command_rows(wire, codec, rounds, calls) + _sensor_rows(wire, codec, rounds, calls)
            + _codec_vs_cantools(wire, rounds, calls))
