"""Bridge hot-path costs against plain cantools measured in the same run (microseconds per op).

1. Encode / decode of one frame: plain cantools Message.encode/decode (the baseline), the
   checked reference path (Wire.encode_checked: range checks + cantools + E2E, i.e. what
   Wire.encode was before the compiled packers), and the compiled fast path (Wire.encode /
   Wire.decode, the bare bridge.fastpack packer/unpacker, Codec.encode of a typed command).
2. Receive: E2EReceiver.check and WireReceiver.receive (E2E + decode) of one frame.
3. One lockstep tick of the link: CanLink.read() of 3 frames (ODOM, IMU, STEER_FB) plus
   CanLink.write() of one DiffDriveCommand, on an in-memory bus with no transport cost (the
   bridge's own cost; target <= 25 us), on python-can's virtual bus (what the SIL pays,
   incl. python-can's recv/send and its per-receiver deep copy) and on bridge.bus.LockstepBus,
   next to python-can's cost alone for the same frames.
4. Share of the bridge in a profiled 20 s lockstep SIL run (cProfile own time by package),
   and the unprofiled CPU time per tick of that run on python-can's virtual bus (what
   `sil --bus virtual`) against the same run on bridge.bus.LockstepBus (`can:lockstep:`, the
   default).

Timings: sections 1-2 best of 7 repeated loops, section 3 the median of 20,000 individually
timed calls, section 4 CPU time best of 3; all meant to be robust to other load on the machine.
"""

from __future__ import annotations

import collections
import cProfile
import pstats
import statistics
import time
import uuid
from collections.abc import Callable
from typing import Any

import can

from bridge.bus import FastCopyMessage, open_bus
from bridge.can_link import CanLink
from bridge.codec import Codec
from bridge.wire import Wire
from controller.types import DiffDriveCommand, DriveMode

TARGET_TICK_US = 25.0
"""Brief H3b: read() of ~3 frames + write() of one command, bridge cost [us]."""


def best_us(fn: Callable[[], Any], n: int = 5000, repeats: int = 7) -> float:
    """Best-of-`repeats` mean cost of fn() [us] over n calls."""
    fn()
    best = float("inf")
    for _ in range(repeats):
        t0 = time.perf_counter()
        for _ in range(n):
            fn()
        best = min(best, (time.perf_counter() - t0) / n)
    return best * 1e6


class MemoryBus(can.BusABC):
    """python-can bus with a deque for recv() and a no-op send(): no transport cost."""

    def __init__(self, channel: object = None, **kwargs: object) -> None:
        """Empty bus."""
        self.frames: collections.deque[can.Message] = collections.deque()
        self.channel_info = "memory"
        super().__init__(channel=channel, **kwargs)

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        """Discard."""

    def recv(self, timeout: float | None = None) -> can.Message | None:
        """Next queued frame or None."""
        f = self.frames
        return f.popleft() if f else None


def _vehicle_frames(wire: Wire, n: int) -> list[list[can.Message]]:
    """n ticks of (ODOM, IMU, STEER_FB) frames with consecutive counters."""
    s = wire.sender()
    out = []
    for i in range(n):
        out.append([can.Message(arbitration_id=a, data=d, is_extended_id=False) for a, d in (
            s.encode("ODOM", {"VehicleTime": 1.0 + 0.01 * i, "LeftTicks": 100 + i,
                              "RightTicks": 200 + i}),
            s.encode("IMU", {"YawRate": 0.1, "AccelX": 0.2, "AccelY": -0.1}),
            s.encode("STEER_FB", {"SteerAngle": 0.1}))])
    return out


def _tick_cost(link: CanLink, feed: Callable[[list[can.Message]], None],
               drain: Callable[[], None], frames: list[list[can.Message]],
               n: int = 20000) -> tuple[float, float]:
    """Median cost [us] of read() with one tick's frames queued, and of write().

    Each call is timed on its own and the median taken, so calls preempted by other load
    on the machine do not count (a mean would include them).
    """
    cmd = DiffDriveCommand(DriveMode.DRIVE, 0.5, 0.6)
    pc = time.perf_counter
    tr: list[float] = []
    tw: list[float] = []
    for k in range(n):
        feed(frames[k % len(frames)])
        a = pc()
        m = link.read()
        b = pc()
        link.write(cmd)
        c = pc()
        drain()
        tr.append(b - a)
        tw.append(c - b)
    assert len(m.odometry) == 1 and len(m.imu) == 1 and len(m.steering) == 1
    return statistics.median(tr) * 1e6, statistics.median(tw) * 1e6


def _python_can_costs(a: can.BusABC, b: can.BusABC, plain: can.Message,
                      fast: can.Message, n: int = 2000, repeats: int = 7
                      ) -> tuple[float, float, float, float]:
    """Best-of costs [us] of virtual send (plain, FastCopyMessage), recv of a queued frame,
    and recv on an empty queue; a sends, b receives."""
    pc = time.process_time
    best = [float("inf")] * 4
    for _ in range(repeats):
        for i, msg in enumerate((plain, fast)):
            t0 = pc()
            for _ in range(n):
                a.send(msg)
            best[i] = min(best[i], (pc() - t0) / n)
            if i == 1:  # time the recv of the n queued frames
                t0 = pc()
                for _ in range(n):
                    b.recv(timeout=0)
                best[2] = min(best[2], (pc() - t0) / n)
            else:
                while b.recv(timeout=0) is not None:
                    pass
        t0 = pc()
        for _ in range(n):
            b.recv(timeout=0)
        best[3] = min(best[3], (pc() - t0) / n)
    return best[0] * 1e6, best[1] * 1e6, best[2] * 1e6, best[3] * 1e6


def bench_codec(wire: Wire) -> float:
    """Section 1 and 2; returns the cantools encode baseline [us]."""
    codec = Codec(wire)
    odom = {"VehicleTime": 12.3456, "LeftTicks": 1234, "RightTicks": 54321}
    dd = {"Mode": 1, "LeftSpeed": 0.512, "RightSpeed": -0.25}
    cm_odom, cm_dd = wire.db.get_message_by_name("ODOM"), wire.db.get_message_by_name("DD_CMD")
    full_odom = {"CRC": 0, "Counter": 0, **odom}
    full_dd = {"CRC": 0, "Counter": 0, **dd}
    arb, data = wire.encode("ODOM", odom, 3)
    pack = wire.packer("ODOM")
    unpack = wire.unpacker("ODOM")
    cmd = DiffDriveCommand(DriveMode.DRIVE, 0.512, -0.25)
    rows = [
        ("cantools Message.encode ODOM (baseline)",
         best_us(lambda: cm_odom.encode(full_odom, scaling=True, padding=False, strict=False))),
        ("cantools Message.encode DD_CMD (baseline)",
         best_us(lambda: cm_dd.encode(full_dd, scaling=True, padding=False, strict=False))),
        ("Wire.encode_checked ODOM (checks+cantools+E2E)",
         best_us(lambda: wire.encode_checked("ODOM", odom, 3))),
        ("Wire.encode ODOM (compiled, incl. E2E)", best_us(lambda: wire.encode("ODOM", odom, 3))),
        ("Wire.encode DD_CMD (compiled, incl. E2E)",
         best_us(lambda: wire.encode("DD_CMD", dd, 3))),
        ("  bare packer ODOM", best_us(lambda: pack(3, 12.3456, 1234, 54321))),
        ("Codec.encode_checked DiffDriveCommand", best_us(lambda: codec.encode_checked(cmd, 3))),
        ("Codec.encode DiffDriveCommand (compiled)", best_us(lambda: codec.encode(cmd, 3))),
        ("cantools Message.decode ODOM (baseline)",
         best_us(lambda: cm_odom.decode(data, decode_choices=False, scaling=True))),
        ("Wire.decode_checked ODOM (cantools)", best_us(lambda: wire.decode_checked(arb, data))),
        ("Wire.decode ODOM (compiled, dict)", best_us(lambda: wire.decode(arb, data))),
        ("  bare unpacker ODOM (tuple)", best_us(lambda: unpack(data))),
    ]
    rx = wire.receiver("VEH")
    frames = [wire.encode("ODOM", odom, c)[1] for c in range(16)]
    it = iter(range(1 << 62))
    rows.append(("E2EReceiver.check ODOM",
                 best_us(lambda: rx.e2e.check(arb, frames[next(it) & 15]))))
    rows.append(("WireReceiver.receive ODOM (E2E + decode)",
                 best_us(lambda: rx.receive(arb, frames[next(it) & 15]))))
    base = rows[0][1]
    print(f"{'operation':52s} {'us/op':>8s} {'x cantools encode':>18s}")
    for label, us in rows:
        print(f"{label:52s} {us:8.2f} {us / base:18.2f}")
    return base


def bench_link(wire: Wire, base_us: float) -> float:
    """Section 3 (base_us = cantools encode baseline [us]); returns the bridge tick cost [us]."""
    frames = _vehicle_frames(wire, 16)
    mem = MemoryBus()
    link = CanLink(mem, clock_now=time.perf_counter, wire=wire, mode="poll")
    _tick_cost(link, mem.frames.extend, lambda: None, frames, n=3000)  # warm-up
    r_mem, w_mem = _tick_cost(link, mem.frames.extend, lambda: None, frames)
    link.close()

    ch = f"bench-{uuid.uuid4().hex[:8]}"
    vehicle = open_bus(f"can:virtual:{ch}")
    vlink = CanLink(open_bus(f"can:virtual:{ch}"), clock_now=time.perf_counter, wire=wire,
                    mode="poll")

    def feed(fs: list[can.Message]) -> None:
        for m in fs:
            vehicle.send(m)

    def drain() -> None:
        vehicle.recv(timeout=0)

    r_virt, w_virt = _tick_cost(vlink, feed, drain, frames)

    lch = f"bench-lockstep-{uuid.uuid4().hex[:8]}"
    lvehicle = open_bus(f"can:lockstep:{lch}")
    llink = CanLink(open_bus(f"can:lockstep:{lch}"), clock_now=time.perf_counter, wire=wire,
                    mode="poll")

    def lfeed(fs: list[can.Message]) -> None:
        for m in fs:
            lvehicle.send(m)

    r_lock, w_lock = _tick_cost(llink, lfeed, lambda: lvehicle.recv(timeout=0), frames)
    llink.close()
    lvehicle.shutdown()

    # python-can alone: 4 recv (3 frames + the empty one) and 1 send of a command frame
    a, b = open_bus(f"can:virtual:{ch}-raw"), open_bus(f"can:virtual:{ch}-raw")
    plain = can.Message(arbitration_id=0x100, data=bytes(8), is_extended_id=False)
    fast = FastCopyMessage(arbitration_id=0x100, data=bytes(8), is_extended_id=False)
    send_plain, send_fast, recv_full, recv_empty = _python_can_costs(a, b, plain, fast)
    recv4_us = 3 * recv_full + recv_empty
    for bus in (a, b, vehicle):
        bus.shutdown()
    vlink.close()

    print(f"\n{'link tick (poll mode)':52s} {'read 3':>8s} {'write 1':>8s} {'total':>8s}")
    print(f"{'CanLink on an in-memory bus (bridge cost)':52s} {r_mem:8.2f} {w_mem:8.2f} "
          f"{r_mem + w_mem:8.2f}")
    print(f"{'CanLink on the python-can virtual bus':52s} {r_virt:8.2f} {w_virt:8.2f} "
          f"{r_virt + w_virt:8.2f}")
    print(f"{'CanLink on bridge.bus.LockstepBus (can:lockstep:)':52s} {r_lock:8.2f} "
          f"{w_lock:8.2f} {r_lock + w_lock:8.2f}")
    print(f"{'python-can virtual bus alone (4 recv, 1 send)':52s} {recv4_us:8.2f} "
          f"{send_fast:8.2f} {recv4_us + send_fast:8.2f}")
    print(f"  virtual send of a can.Message (deepcopy per receiver): {send_plain:.2f} us, "
          f"of a bridge.bus.FastCopyMessage: {send_fast:.2f} us")
    verdict = "met" if r_mem + w_mem <= TARGET_TICK_US else "NOT met"
    print(f"target: bridge read(3) + write(1) <= {TARGET_TICK_US:g} us: {verdict} "
          f"({r_mem + w_mem:.1f} us = {(r_mem + w_mem) / base_us:.1f} cantools encodes of "
          f"this run; under other load both scale together)")
    return r_mem + w_mem


def _sil_cpu_us_per_tick(run_sil: Any, scenario: Any, lockstep: bool,
                         repeats: int = 3) -> tuple[float, Any]:
    """Best-of CPU time per 10 ms tick [us] of a 20 s run; lockstep: can:lockstep buses."""
    import tools.sil as sil
    from bridge.links import open_link

    saved = sil.open_bus, sil.open_link
    if lockstep:
        def swap(link: str) -> str:
            return link.replace("can:virtual:", "can:lockstep:", 1)

        sil.open_bus = lambda link, **kw: open_bus(swap(link), **kw)  # type: ignore[assignment]
        sil.open_link = lambda link, **kw: open_link(swap(link), **kw)  # type: ignore[assignment]
    try:
        best, r = float("inf"), None
        for _ in range(repeats):
            t0 = time.process_time()
            r = run_sil(scenario, seed=1, max_time_s=20, record=False)
            best = min(best, (time.process_time() - t0) / (r.sim_time_s * 100.0))
    finally:
        sil.open_bus, sil.open_link = saved
    return best * 1e6, r


def bench_sil_share() -> None:
    """Section 4: cProfile own time of a 20 s lockstep SIL run, grouped by package."""
    try:
        from firmware_sim.scenario import load_scenario
        from tools.sil import run_sil
    except ImportError as exc:  # pragma: no cover - the SIL is another helper's work
        print(f"\nSIL share skipped: {exc}")
        return
    scenario = load_scenario(None)
    virt_us, r = _sil_cpu_us_per_tick(run_sil, scenario, lockstep=False)
    lock_us, _ = _sil_cpu_us_per_tick(run_sil, scenario, lockstep=True)
    prof = cProfile.Profile()
    prof.enable()
    run_sil(scenario, seed=1, max_time_s=20, record=False)
    prof.disable()
    groups: dict[str, float] = collections.defaultdict(float)
    stats = pstats.Stats(prof).stats  # type: ignore[attr-defined]
    for (path, _, _), (_, _, tottime, _, _) in stats.items():
        p = path.replace("\\", "/")
        for key in ("/bridge/", "/firmware_sim/", "/controller/", "/tools/", "/can/",
                    "/cantools/", "/filterpy/", "/numpy/", "/scipy/"):
            if key in p:
                groups[key.strip("/")] += tottime
                break
        else:
            groups["other (stdlib, builtins)"] += tottime
    total = sum(groups.values())
    print(f"\nSIL 20 s, seed 1 (docked: {r.docked}, {r.sim_time_s:.1f} s simulated), CPU time "
          f"per 10 ms tick, best of 3:")
    print(f"  python-can virtual bus (sil --bus virtual) {virt_us:7.0f} us "
          f"({1e4 / virt_us:5.1f}x real time on one core)")
    print(f"  bridge.bus.LockstepBus (can:lockstep:)     {lock_us:7.0f} us "
          f"({1e4 / lock_us:5.1f}x), saves {virt_us - lock_us:.0f} us per tick")
    print("cProfile own time by package (profiled run, virtual bus):")
    for key, t in sorted(groups.items(), key=lambda kv: -kv[1]):
        print(f"  {key:28s} {100.0 * t / total:5.1f} %")


def main() -> int:
    """Print every section; 0 always (figures, not a pass/fail gate)."""
    wire = Wire()
    base = bench_codec(wire)
    bench_link(wire, base)
    bench_sil_share()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
