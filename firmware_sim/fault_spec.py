"""Fault injection settings of a scenario: the [faults] table (FaultSpec) and its event syntax.

Events are given as strings, e.g. `dock_blackout = "13:2"` (a window START:DURATION [s]),
`freeze = "encoder@3:3"` (a sensor frozen from 3 s for 3 s), `glitch = ...`; the CLI's
`--faults SPEC` uses the same keys (firmware_sim.scenario.parse_fault_spec).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

from firmware_sim.schema_fields import ScenarioError, _choice, _events, _num

FREEZE_SENSORS = ("imu", "encoder", "dock", "steer", "battery")
GLITCH_SIDES = ("left", "right", "both")


@dataclass(frozen=True, slots=True)
class Window:
    """A time window [start_s, start_s + duration_s) of sim time [s]."""

    start_s: float
    duration_s: float

    def contains(self, t_s: float) -> bool:
        """True if t_s [s] is inside the window."""
        return self.start_s <= t_s < self.start_s + self.duration_s


@dataclass(frozen=True, slots=True)
class FreezeEvent:
    """A sensor whose output is held at its last value during `window`."""

    sensor: str
    window: Window


@dataclass(frozen=True, slots=True)
class GlitchEvent:
    """An encoder counter jump of `ticks` on `side` at time t_s [s]."""

    side: str
    t_s: float
    ticks: int


def _parse_float(key: str, text: str, what: str) -> float:
    """Parse a float for fault event `key`, naming the key and value on error."""
    try:
        value = float(text)
    except ValueError:
        raise ScenarioError(f"faults.{key}: {what} {text!r} is not a number") from None
    if not math.isfinite(value) or value < 0.0:
        raise ScenarioError(f"faults.{key}: {what} {text!r} must be a finite number >= 0")
    return value


def _parse_window(key: str, text: str) -> Window:
    """Parse "START:DURATION" [s]."""
    parts = text.split(":")
    if len(parts) != 2:
        raise ScenarioError(f"faults.{key} = {text!r}: expected 'START:DURATION' in seconds")
    return Window(_parse_float(key, parts[0], "start"), _parse_float(key, parts[1], "duration"))


def _split_target(key: str, text: str, what: str, allowed: Sequence[str],
                  form: str) -> tuple[str, str]:
    """Split "TARGET@REST" with TARGET one of `allowed`; ScenarioError naming key and form."""
    target, sep, rest = text.partition("@")
    if not sep:
        raise ScenarioError(f"faults.{key} = {text!r}: expected {form!r}")
    if target not in allowed:
        raise ScenarioError(
            f"faults.{key} = {text!r}: {what} {target!r} not one of {', '.join(allowed)}"
        )
    return target, rest


def _parse_freeze(key: str, text: str) -> FreezeEvent:
    """Parse "SENSOR@START:DURATION"."""
    sensor, rest = _split_target(key, text, "sensor", FREEZE_SENSORS, "SENSOR@START:DURATION")
    return FreezeEvent(sensor, _parse_window(key, rest))


def _parse_glitch(key: str, text: str) -> GlitchEvent:
    """Parse "SIDE@T[:TICKS]" (TICKS default 1000, may be negative)."""
    side, rest = _split_target(key, text, "side", GLITCH_SIDES, "SIDE@T[:TICKS]")
    t_text, _, ticks_text = rest.partition(":")
    ticks = 1000
    if ticks_text:
        try:
            ticks = int(ticks_text)
        except ValueError:
            raise ScenarioError(f"faults.{key} = {text!r}: TICKS must be an integer") from None
        if not -32767 <= ticks <= 32767:
            raise ScenarioError(f"faults.{key} = {text!r}: TICKS {ticks} not in [-32767, 32767]")
    return GlitchEvent(side, _parse_float(key, t_text, "time"), ticks)


def _parse_time(key: str, text: str) -> float:
    """Parse "T" [s]."""
    return _parse_float(key, text, "time")


_EVENT_PARSERS = {"window": _parse_window, "freeze": _parse_freeze, "glitch": _parse_glitch,
                  "time": _parse_time}


@dataclass(frozen=True, slots=True)
class FaultSpec:
    """[faults] / --faults SPEC: fault injection on the vehicle side.

    Rates are per frame; delay and jitter in seconds (delay 40 +- 20 ms: delay=0.02,
    jitter=0.04); event times (busoff, outage, estop, freeze, encoder_glitch, dock_blackout)
    are sim time [s] since the start of the run.
    """

    loss: float = _num(0.0, 0.0, 1.0, "probability a frame is lost")
    dup: float = _num(0.0, 0.0, 1.0, "probability a frame is duplicated")
    corrupt: float = _num(0.0, 0.0, 1.0, "probability 1-3 bits of a frame are flipped")
    delay: float = _num(0.0, 0.0, 1.0, "constant extra frame delay [s]")
    jitter: float = _num(0.0, 0.0, 1.0, "extra delay uniform in [0, jitter] [s]")
    reorder: float = _num(0.0, 0.0, 1.0, "probability a frame is overtaken by the next one")
    apply_to: str = _choice("both", ("both", "tx", "rx"), "frames sent (tx), received (rx)")
    busoff: tuple[Window, ...] = _events(
        "window", "START:DURATION",
        "bus-off periods (nothing passes; the controller's sends raise, error frames arrive)")
    outage: tuple[Window, ...] = _events(
        "window", "START:DURATION", "total bus outage (nothing passes either way, no error)")
    estop: tuple[float, ...] = _events(
        "time", "T", "the vehicle's e-stop is pressed at T [s] (latches until cleared)")
    freeze: tuple[FreezeEvent, ...] = _events(
        "freeze", "SENSOR@START:DURATION", "frozen sensor (" + "|".join(FREEZE_SENSORS) + ")"
    )
    encoder_glitch: tuple[GlitchEvent, ...] = _events(
        "glitch", "SIDE@T[:TICKS]", "encoder counter jump (left|right|both)"
    )
    dock_blackout: tuple[Window, ...] = _events(
        "window", "START:DURATION", "dock sensor sees nothing"
    )
    heartbeat_loss: tuple[Window, ...] = _events(
        "window", "START:DURATION", "MAVLink vehicle sends no autopilot HEARTBEAT"
    )

    def frame_faults_active(self) -> bool:
        """True if any per-frame fault (loss, dup, ...) or a bus-off is configured."""
        return bool(
            self.loss or self.dup or self.corrupt or self.delay or self.jitter or self.reorder
            or self.busoff or self.outage
        )
