"""Acceptance 5: same seed, same run: two 60 s lockstep runs give identical truth and frames."""

from __future__ import annotations

import dataclasses
import hashlib
import math

from firmware_sim.scenario import Scenario, SimParams, with_faults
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


def _split_run(scenario: Scenario, cmd_every_s: float, split: int,
               n_cmds: int = 250) -> tuple[list[Truth], list[tuple[float, int, bytes]]]:
    """Commands every cmd_every_s; each command period stepped as `split` equal steps."""
    h = Harness(with_faults(scenario, "loss=0.05,jitter=0.003"), seed=9)
    try:
        truths = []
        for i in range(n_cmds):
            h.dd(0.3, 0.3 + 0.1 * math.sin(0.02 * i))
            for _ in range(split):
                h.sim.step(cmd_every_s / split)
            truths.append(h.sim.truth)
        return truths, list(h.frames)
    finally:
        h.close()


def test_caller_dt_that_is_a_multiple_of_the_substep_does_not_change_the_run() -> None:
    """Default 10 ms substep: step(0.02) == two step(0.01); 1 ms substep: step(0.01) == 10 x."""
    assert _split_run(Scenario(), 0.02, 1) == _split_run(Scenario(), 0.02, 2)
    fine = dataclasses.replace(Scenario(), sim=SimParams(substep_s=0.001))
    assert _split_run(fine, 0.01, 1) == _split_run(fine, 0.01, 10)


def test_caller_dt_inside_a_substep_splits_only_the_plant_integration() -> None:
    """Ten step(0.001) on the 10 ms grid: same frames (ids, times), pose equal to rounding."""
    truth_a, frames_a = _split_run(Scenario(), 0.01, 1)
    truth_b, frames_b = _split_run(Scenario(), 0.01, 10)
    assert [(t, a) for t, a, _ in frames_a] == [(t, a) for t, a, _ in frames_b]
    worst = max(math.hypot(a.x_m - b.x_m, a.y_m - b.y_m) for a, b in zip(truth_a, truth_b,
                                                                         strict=True))
    assert worst < 1e-6
    assert math.hypot(truth_a[-1].x_m - truth_a[0].x_m, truth_a[-1].y_m - truth_a[0].y_m) > 0.5
    same = sum(fa == fb for fa, fb in zip(frames_a, frames_b, strict=True))
    assert same >= 0.95 * len(frames_a)  # a rounding difference may flip an LSB, rarely
    print(f"\n10 x step(0.001) vs step(0.01): worst pose difference {worst:.1e} m, "
          f"{same}/{len(frames_a)} frames bit-identical")
