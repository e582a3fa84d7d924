"""Robust MAVLink framing: a byte stream in, CRC-checked (and signature-checked) packets out.

MavlinkFramer.feed(data) splits a byte stream into MAVLink 1/2 packets, checks each packet's
CRC (with the message's CRC_EXTRA, so a packet of an unknown dialect message cannot be
checked), then, when a Signer is given, its signature (bridge.mavlink_signing: signature before
timestamp), and decodes accepted packets with pymavlink. Nothing raises: every rejected byte or
packet is counted in `counts` by class:

    garbage_bytes    bytes skipped while looking for a start marker
    bad_header       a start marker whose header cannot be a packet (unknown incompat flags)
    crc_error        a complete packet whose CRC does not match
    truncated        a packet cut short: a valid packet starts inside its claimed length
    unknown_id       a message id the dialect does not know (cannot be CRC-checked)
    decode_error     CRC right but pymavlink cannot decode the payload
    unsigned, bad_signature, replayed, stale_stream   (signing on only; see SigCheck)
    seq_lost         packets missing by the per-(system, component) sequence numbers
    ok               packets accepted

A packet whose header claims more bytes than have arrived waits for the next feed.
"""

from __future__ import annotations

from typing import Any

from pymavlink.dialects.v20 import ardupilotmega as _dialect

from bridge.mavlink_signing import IFLAG_SIGNED, SIGNATURE_BLOCK_LEN, SigCheck, Signer

STX_V1 = 0xFE
STX_V2 = 0xFD
_MAP = _dialect.mavlink_map
_X25 = _dialect.x25crc
COUNT_NAMES = ("ok", "garbage_bytes", "bad_header", "crc_error", "truncated", "unknown_id",
               "decode_error", "unsigned", "bad_signature", "replayed", "stale_stream",
               "seq_lost")
"""Keys of MavlinkFramer.counts."""
_SIG_COUNT = {SigCheck.UNSIGNED: "unsigned", SigCheck.BAD_SIGNATURE: "bad_signature",
              SigCheck.REPLAYED: "replayed", SigCheck.STALE_STREAM: "stale_stream"}
_MAX_BUFFER = 1 << 20


def frame_length(buf: bytes | bytearray, i: int) -> int:
    """Total length [bytes] of the packet starting at buf[i] (0: header incomplete, -1: bad)."""
    n = len(buf) - i
    stx = buf[i]
    if stx == STX_V2:
        if n < 3:
            return 0
        flags = buf[i + 2]
        if flags & ~IFLAG_SIGNED:
            return -1
        return 12 + buf[i + 1] + (SIGNATURE_BLOCK_LEN if flags & IFLAG_SIGNED else 0)
    if n < 2:
        return 0
    return 8 + buf[i + 1]


def _crc_ok(buf: bytes | bytearray, i: int, length: int) -> tuple[bool, bool]:
    """(known message id, CRC right) for the complete packet buf[i:i+length]."""
    v2 = buf[i] == STX_V2
    hlen = 10 if v2 else 6
    plen = buf[i + 1]
    msgid = (buf[i + 7] | buf[i + 8] << 8 | buf[i + 9] << 16) if v2 else buf[i + 5]
    spec = _MAP.get(msgid)
    if spec is None:
        return False, False
    end = i + hlen + plen
    crc = _X25(bytes(buf[i + 1:end]))
    crc.accumulate(bytes((spec.crc_extra,)))
    return True, crc.crc == (buf[end] | buf[end + 1] << 8)


class MavlinkFramer:
    """Byte stream -> accepted pymavlink messages, with per-class counters (never raises)."""

    def __init__(self, signer: Signer | None = None) -> None:
        """signer: with one, only packets signed with its key and fresh are accepted."""
        self.signer = signer
        self._buf = bytearray()
        self._decoder = _dialect.MAVLink(None)  # no key: signatures are checked by the Signer
        self._decoder.robust_parsing = True
        self._seq: dict[tuple[int, int], int] = {}
        self.counts = dict.fromkeys(COUNT_NAMES, 0)

    def feed(self, data: bytes | bytearray) -> list[Any]:
        """Accepted messages (pymavlink MAVLink_message, oldest first) completed by `data`."""
        buf = self._buf
        if data:
            buf += data
        out: list[Any] = []
        i = 0
        n = len(buf)
        counts = self.counts
        while i < n:
            j = self._next_stx(buf, i, n)
            if j < 0:
                counts["garbage_bytes"] += n - i
                i = n
                break
            counts["garbage_bytes"] += j - i
            i = j
            length = frame_length(buf, i)
            if length < 0:
                counts["bad_header"] += 1
                i += 1
                continue
            if length == 0 or n - i < max(length, 10 if buf[i] == STX_V2 else 6):
                break  # wait for the rest
            known, ok = _crc_ok(buf, i, length)
            if not known:
                counts["unknown_id"] += 1
                # trust the length only if another packet (or the end of data) follows it
                end = i + length
                i = end if end == n or buf[end] in (STX_V1, STX_V2) else i + 1
                continue
            if not ok:
                i = self._skip_broken(buf, i, length, n)
                continue
            packet = bytes(buf[i:i + length])
            i += length
            msg = self._accept(packet)
            if msg is not None:
                out.append(msg)
        del buf[:i]
        if len(buf) > _MAX_BUFFER:  # cannot happen with valid lengths; a guard all the same
            counts["garbage_bytes"] += len(buf)
            buf.clear()
        return out

    @staticmethod
    def _next_stx(buf: bytearray, i: int, n: int) -> int:
        """Index of the next start marker at or after i (-1 if none)."""
        a = buf.find(b"\xfd", i, n)
        b = buf.find(b"\xfe", i, a if a >= 0 else n)
        return b if b >= 0 else a

    def _skip_broken(self, buf: bytearray, i: int, length: int, n: int) -> int:
        """After a CRC failure at i: truncated if a valid packet starts inside it, else CRC."""
        j = i + 1
        end = min(i + length, n)
        while True:
            j = self._next_stx(buf, j, end)
            if j < 0:
                break
            inner = frame_length(buf, j)
            if inner > 0 and n - j >= max(inner, 10):
                known, ok = _crc_ok(buf, j, inner)
                if known and ok:
                    self.counts["truncated"] += 1
                    return j
            j += 1
        self.counts["crc_error"] += 1
        return i + 1

    def _accept(self, packet: bytes) -> Any:
        """Signature check, decode, sequence bookkeeping for one CRC-valid packet."""
        counts = self.counts
        if self.signer is not None:
            result = self.signer.check(packet)
            if result is not SigCheck.OK:
                counts[_SIG_COUNT[result]] += 1
                return None
        try:
            msg = self._decoder.decode(bytearray(packet))
        except Exception:  # pymavlink raises MAVError, struct.error, ValueError...
            counts["decode_error"] += 1
            return None
        if msg.get_type() == "BAD_DATA" or msg.get_type() == "UNKNOWN":
            counts["decode_error"] += 1
            return None
        v2 = packet[0] == STX_V2
        key = (packet[5], packet[6]) if v2 else (packet[3], packet[4])
        seq = packet[4] if v2 else packet[2]
        last = self._seq.get(key)
        if last is not None:
            counts["seq_lost"] += (seq - last - 1) & 0xFF
        self._seq[key] = seq
        counts["ok"] += 1
        return msg

    @property
    def pending_bytes(self) -> int:
        """Bytes buffered waiting for the rest of a packet."""
        return len(self._buf)
