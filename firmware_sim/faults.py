"""Frame-level fault injection on the vehicle side: loss, corruption, delay + jitter, dup, reorder.

One `FrameFaults` per direction ("tx": frames the vehicle sends, "rx": commands it
receives), each with its own random source. Per frame, in this order (a fixed five
uniform draws per offered frame, so each rate is independent of the others):

1. bus-off / outage: inside a `busoff` or `outage` window the frame is dropped (both
   directions, whatever `apply_to` says: a bus-off CAN controller neither sends nor
   receives; an outage is a cut bus: nothing passes, nobody is told). The controller side of
   a bus-off (its sends raise, error frames arrive) is tools.fault_bus.BusOffBus;
2. loss: dropped with probability `loss`;
3. corruption: with probability `corrupt`, 1 to 3 distinct random bits of the 8 data
   bytes are flipped (the E2E CRC at the receiver classifies it CRC_ERROR);
4. delay: released `delay + jitter * U[0, 1)` seconds later (never before an earlier
   frame's release: a CAN controller queue keeps order unless a frame is reordered);
5. duplication: with probability `dup` a second, identical copy follows right after;
6. reordering: with probability `reorder` the frame is held back and released right
   after the next frame of the same direction (or after REORDER_HOLD_S at the latest).

A frame whose release time falls inside a bus-off or outage window is dropped too.
Times are integer microseconds of sim time (exact, no float drift).
"""

from __future__ import annotations

import heapq
from dataclasses import dataclass

from firmware_sim.rng import RandomSource
from firmware_sim.scenario import FaultSpec

REORDER_HOLD_S = 0.05
"""Longest time a held-back (reordered) frame waits for a frame to overtake it [s]."""


@dataclass(slots=True)
class FaultStats:
    """Counters of one direction: frames offered and what happened to them."""

    offered: int = 0
    lost: int = 0
    busoff_dropped: int = 0
    outage_dropped: int = 0
    corrupted: int = 0
    duplicated: int = 0
    reordered: int = 0
    delivered: int = 0


class FrameFaults:
    """Applies the per-frame faults of a FaultSpec to one direction of traffic."""

    def __init__(self, spec: FaultSpec, rng: RandomSource, direction: str) -> None:
        if direction not in ("tx", "rx"):
            raise ValueError(f"direction = {direction!r}: expected 'tx' or 'rx'")
        active = spec.apply_to in ("both", direction)
        self.direction = direction
        self._rng = rng
        self._loss = spec.loss if active else 0.0
        self._corrupt = spec.corrupt if active else 0.0
        self._dup = spec.dup if active else 0.0
        self._reorder = spec.reorder if active else 0.0
        self._delay_us = round(spec.delay * 1e6) if active else 0
        self._jitter_us = spec.jitter * 1e6 if active else 0.0
        self._busoff = tuple(
            (round(w.start_s * 1e6), round((w.start_s + w.duration_s) * 1e6)) for w in spec.busoff
        )
        self._outage = tuple(
            (round(w.start_s * 1e6), round((w.start_s + w.duration_s) * 1e6)) for w in spec.outage
        )
        self.passthrough = not (
            self._loss or self._corrupt or self._dup or self._reorder or self._delay_us
            or self._jitter_us or self._busoff or self._outage
        )
        """No fault configured: frames go straight through (fast path)."""
        self.stats = FaultStats()
        self._queue: list[tuple[int, int, int, bytes]] = []
        self._seq = 0
        self._last_release_us = 0
        self._held: tuple[int, int, bytes] | None = None  # (deadline_us, arb_id, data)
        self._direct: list[tuple[int, bytes]] = []

    def busoff_at(self, t_us: int) -> bool:
        """True if t_us [us] lies in a bus-off window."""
        for a, b in self._busoff:
            if a <= t_us < b:
                return True
        return False

    def outage_at(self, t_us: int) -> bool:
        """True if t_us [us] lies in a total-outage window."""
        for a, b in self._outage:
            if a <= t_us < b:
                return True
        return False

    def busoff_ended(self, t0_us: int, t1_us: int) -> bool:
        """True if a bus-off window ends in (t0_us, t1_us]."""
        return any(t0_us < b <= t1_us for _, b in self._busoff)

    def push(self, t_us: int, arb_id: int, data: bytes) -> None:
        """Offer one frame at sim time t_us [us]."""
        st = self.stats
        st.offered += 1
        if self.passthrough:
            self._direct.append((arb_id, data))
            return
        u_loss, u_corrupt, u_jitter, u_dup, u_reorder = self._rng.uniforms(5)
        if self._busoff and self.busoff_at(t_us):
            st.busoff_dropped += 1
            return
        if self._outage and self.outage_at(t_us):
            st.outage_dropped += 1
            return
        if u_loss < self._loss:
            st.lost += 1
            return
        if u_corrupt < self._corrupt:
            data = self._flip_bits(data)
            st.corrupted += 1
        release = t_us + self._delay_us + int(self._jitter_us * u_jitter)
        release = max(release, self._last_release_us)
        copies = 2 if u_dup < self._dup else 1
        if copies == 2:
            st.duplicated += 1
        if u_reorder < self._reorder and self._held is None:
            st.reordered += 1
            self._held = (t_us + round(REORDER_HOLD_S * 1e6), arb_id, data)
            if copies == 2:
                self._schedule(release, arb_id, data)
            return
        for _ in range(copies):
            self._schedule(release, arb_id, data)
        if self._held is not None:
            _, hid, hdata = self._held
            self._held = None
            self._schedule(release, hid, hdata)

    def _schedule(self, release_us: int, arb_id: int, data: bytes) -> None:
        self._last_release_us = release_us
        heapq.heappush(self._queue, (release_us, self._seq, arb_id, data))
        self._seq += 1

    def _flip_bits(self, data: bytes) -> bytes:
        """Flip 1..3 distinct random bits of `data`."""
        rng = self._rng
        n_bits = 8 * len(data)
        if n_bits == 0:
            return data
        count = min(1 + int(3 * rng.uniform()), n_bits)
        buf = bytearray(data)
        chosen: set[int] = set()
        while len(chosen) < count:
            chosen.add(int(n_bits * rng.uniform()) % n_bits)
        for bit in chosen:
            buf[bit // 8] ^= 1 << (bit % 8)
        return bytes(buf)

    def pop_due(self, t_us: int) -> list[tuple[int, bytes]]:
        """Frames (arb_id, data) whose release time is <= t_us [us], in release order."""
        if self.passthrough:
            out = self._direct
            if out:
                self._direct = []
                self.stats.delivered += len(out)
            return out
        if self._held is not None and self._held[0] <= t_us:
            deadline, hid, hdata = self._held
            self._held = None
            self._schedule(max(deadline, self._last_release_us), hid, hdata)
        out: list[tuple[int, bytes]] = []
        q = self._queue
        while q and q[0][0] <= t_us:
            release, _, arb_id, data = heapq.heappop(q)
            if self._busoff and self.busoff_at(release):
                self.stats.busoff_dropped += 1
                continue
            if self._outage and self.outage_at(release):
                self.stats.outage_dropped += 1
                continue
            out.append((arb_id, data))
        self.stats.delivered += len(out)
        return out

    @property
    def pending(self) -> int:
        """Frames queued (delayed or held back) but not yet released."""
        return len(self._queue) + (self._held is not None) + len(self._direct)
