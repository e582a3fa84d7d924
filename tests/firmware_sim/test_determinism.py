"""Acceptance 5: same seed, same run: two 60 s lockstep runs give identical truth and frames."""

from __future__ import annotations

import hashlib
import math

from firmware_sim.scenario import Scenario, with_faults
from firmware_sim.vehicle import Truth
from tests.firmware_sim.harness import Harness

FAULTS = ("loss=0.02,dup=0.01,corrupt=0.005,delay=0.002,jitter=0.002,reorder=0.01,"
          "busoff=20:0.3,freeze=imu@30:2,encoder_glitch=left@35,dock_blackout=40:2")


def _run(seed: int, seconds: float = 60.0) -> tuple[list[Truth], list[tuple[float, int, bytes]]]:
    """A scripted controller: a slow S-curve towards the dock with heartbeats (and clears)."""
    h = Harness(with_faults(Scenario(), FAULTS), seed=seed)
    truths = []
    try:
        for i in range(round(seconds / 0.01)):
            t = i * 0.01
            v = 0.25 + 0.1 * math.sin(0.3 * t)
            w = 0.3 * math.sin(0.5 * t)
            h.dd(v - 0.25 * w, v + 0.25 * w)
            if i % 10 == 0:
                h.send("CTRL_HB", {"Phase": 1, "FaultCode": 0, "ClearWatchdog": 1})
            h.sim.step(0.01)
            truths.append(h.sim.truth)
            h.read()
        return truths, h.frames
    finally:
        h.close()


def _digest(frames: list[tuple[float, int, bytes]]) -> str:
    m = hashlib.sha256()
    for t, a, d in frames:
        m.update(f"{t:.6f}:{a}:".encode() + d)
    return m.hexdigest()


def test_same_seed_gives_bit_identical_truth_and_frames() -> None:
    """Two runs of 60 s with seed 42 (every fault enabled): equal truth and frame sequences."""
    truth_a, frames_a = _run(42)
    truth_b, frames_b = _run(42)
    assert len(truth_a) == 6000
    assert truth_a == truth_b  # float equality: bit-identical
    assert len(frames_a) > 10_000
    assert frames_a == frames_b
    assert _digest(frames_a) == _digest(frames_b)
    # the run did exercise the faults and the vehicle actually moved
    assert math.hypot(truth_a[-1].x_m - truth_a[0].x_m, truth_a[-1].y_m - truth_a[0].y_m) > 1.0
    print(f"\n60 s lockstep: {len(frames_a)} frames, sha256 {_digest(frames_a)[:16]} both runs")


def test_a_different_seed_gives_a_different_run() -> None:
    """Seed 43 differs from seed 42 (noise and faults come from the seed)."""
    truth_a, frames_a = _run(42, seconds=5.0)
    truth_c, frames_c = _run(43, seconds=5.0)
    assert frames_a != frames_c
    assert truth_a[-1] != truth_c[-1]


def test_caller_dt_does_not_change_the_run() -> None:
    """step(0.01) and ten step(0.001) give the same truth and frames (commands every 10 ms)."""
    runs = []
    for sub in (1, 10):
        h = Harness(with_faults(Scenario(), "loss=0.05,jitter=0.003"), seed=9)
        try:
            truths = []
            for i in range(500):
                h.dd(0.3, 0.3 + 0.1 * math.sin(0.01 * i))
                for _ in range(sub):
                    h.sim.step(0.01 / sub)
                truths.append(h.sim.truth)
            runs.append((truths, list(h.frames)))
        finally:
            h.close()
    assert runs[0] == runs[1]
