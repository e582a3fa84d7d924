"""What both lockstep SIL vehicles (CAN VehicleSim, MAVLink MavlinkVehicle) share.

- `Truth`: the ground truth a vehicle reports (side API, never on the wire).
- `due_times_us`: due times k * period in integer microseconds, without drift.
- `LockstepVehicle`: `step(dt_s)` on the firmware's substep grid: read the inputs, then at
  each grid time tick the firmware, advance the plant to the next grid time (split where
  the caller's step ends inside a substep) and run the end-of-substep work.
- `PlantTracker`: around each plant piece, the docked condition, the charging delay and
  the battery; at each grid time, the encoder rim speeds the next firmware tick sees.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Iterator
from typing import NamedTuple

from firmware_sim.car_plant import AckermannPlant
from firmware_sim.firmware import FirmwareState
from firmware_sim.plant import DiffDrivePlant, Dock, PlantState
from firmware_sim.scenario import Scenario
from firmware_sim.sensors import Battery


class Truth(NamedTuple):
    """Ground truth at t_s [s]: reference-point pose in the dock frame and what the vehicle does.

    An immutable named tuple (cheap to take every control tick), compared field by field.

    x_m, y_m [m], yaw_rad [rad, [-pi, pi)]: pose_dock of the reference point (axle centre /
    rear axle); v_mps [m/s] and omega_radps [rad/s]: body velocity of that point at t_s;
    left_mps / right_mps [m/s]: ground speeds of the (rear) wheels at t_s; steer_rad [rad];
    contact: the plate is touched; press_m [m]: press-in depth (<= 0: no contact);
    docked: the docked condition holds; state: firmware state; charging; battery_v [V].
    """

    t_s: float
    x_m: float
    y_m: float
    yaw_rad: float
    v_mps: float
    omega_radps: float
    left_mps: float
    right_mps: float
    steer_rad: float
    docked: bool
    contact: bool
    press_m: float
    state: FirmwareState
    charging: bool
    battery_v: float

    @property
    def pose_dock(self) -> tuple[float, float, float]:
        """(x_m, y_m, yaw_rad) in the dock frame."""
        return (self.x_m, self.y_m, self.yaw_rad)


def due_times_us(rate_hz: float) -> Iterator[int]:
    """Due times k * period [us] (k = 1, 2, ...) of a stream at rate_hz, rounded, without drift.

    Each is computed from k (15 Hz: 66667, 133333, 200000, ...), or counted on in steps of a
    whole-microsecond period (100 Hz: 10000, 20000, ...; itertools.count, so the next due time
    of the every-tick streams is one next() in C).
    """
    period_us = 1e6 / rate_hz
    step_us = round(period_us)
    if period_us == step_us:  # k * period is exact: counting gives the same integers
        return itertools.count(step_us, step_us)
    return (round(k * period_us) for k in itertools.count(1))


class LockstepVehicle:
    """Base of the SIL vehicles: `step(dt_s)` over the substep grid of h_us [us].

    A subclass sets h_us / h_s, `_t_us` = `_next_tick_us` = 0, `plant`, `battery`, `tracker`
    and `ticker` (who ticks, for the error message) and implements `_read_inputs`, `_tick`,
    `_advance`, `_at_grid`.
    """

    h_us: int
    h_s: float
    ticker = "firmware"
    plant: DiffDrivePlant | AckermannPlant
    battery: Battery
    tracker: PlantTracker
    _t_us: int
    _next_tick_us: int
    _step_dt_s = math.nan  # the latest dt_s step() checked and its length in microseconds
    _step_us = 0

    @property
    def t_s(self) -> float:
        """Sim time [s] (vehicle side, starts at 0)."""
        return self._t_us * 1e-6

    @property
    def charging(self) -> bool:
        """Docked for at least dock.charge_delay_s (what the vehicle reports as charging)."""
        return self.tracker.charging

    def _truth(self, state: FirmwareState) -> Truth:
        """Ground truth now with the vehicle's firmware state."""
        s = self.plant.s
        tr = self.tracker
        return Truth(self._t_us * 1e-6, s.x_m, s.y_m, s.yaw_rad, s.v_mps, s.omega_radps,
                     s.left_mps, s.right_mps, s.steer_rad, tr.docked, s.press_m > 0.0,
                     s.press_m, state, tr.charging, self.battery.voltage_v)

    def step(self, dt_s: float) -> None:
        """Advance dt_s [s] (> 0, whole microseconds): read the inputs, tick, send what is due."""
        if dt_s != self._step_dt_s:  # a new dt: checked once, then reused (lockstep: one dt)
            self._step_us = self._step_length_us(dt_s)
            self._step_dt_s = dt_s
        self._read_inputs()
        end_us = self._t_us + self._step_us
        while True:
            t_us = self._t_us
            if t_us == self._next_tick_us:
                self._tick(t_us)
            grid_us = self._next_tick_us
            if end_us >= grid_us:  # the whole rest of the substep (the usual case)
                self._advance(grid_us - t_us, grid_us)
                self._at_grid(grid_us)
                if end_us == grid_us:
                    return
            else:  # the caller's step ends inside the substep: split the plant integration
                self._advance(end_us - t_us, end_us)
                return

    def _step_length_us(self, dt_s: float) -> int:
        """dt_s [s] in whole microseconds (> 0), or the ValueError naming dt_s."""
        n_us = round(dt_s * 1e6) if math.isfinite(dt_s) else 0
        if n_us < 1 or abs(n_us * 1e-6 - dt_s) > 1e-9 * max(1.0, dt_s):
            raise ValueError(
                f"dt_s = {dt_s!r}: expected a positive time in whole microseconds [s] "
                f"(the {self.ticker} ticks every sim.substep_s = {self.h_s} s)"
            )
        return n_us

    def _read_inputs(self) -> None:
        """Take in what the controller sent (now), before the grid loop."""
        raise NotImplementedError

    def _tick(self, t_us: int) -> None:
        """Firmware tick at grid time t_us [us]; sets `_next_tick_us` to the next one."""
        raise NotImplementedError

    def _advance(self, h_us: int, t_end_us: int) -> None:
        """Plant over h_us [us] up to t_end_us [us] (a substep or part of one); sets `_t_us`."""
        raise NotImplementedError

    def _at_grid(self, t_us: int) -> None:
        """End of a substep at grid time t_us [us]: sensors, frames out."""
        raise NotImplementedError


class PlantTracker:
    """Docked / charging state, battery drain and encoder rim speeds of one plant state."""

    __slots__ = ("s", "dock", "battery", "docked", "charging", "rim_left_mps", "rim_right_mps",
                 "_docked_since_us", "_charge_delay_us", "_docked_press_m", "_rim_per_rad",
                 "_prev_left_rad", "_prev_right_rad")

    def __init__(self, scenario: Scenario, s: PlantState, dock: Dock, battery: Battery,
                 h_s: float) -> None:
        self.s = s
        self.dock = dock
        self.battery = battery
        st = scenario.start
        self.docked = dock.docked(st.x_m, st.y_m, math.radians(st.yaw_deg), s.press_m)
        """The docked condition holds (firmware_sim.plant.Dock.docked)."""
        self._charge_delay_us = round(scenario.dock.charge_delay_s * 1e6)
        # started docked ([start] at = "docked"): it has stood there for a while, charging
        self._docked_since_us: int | None = (
            None if not self.docked else -self._charge_delay_us if st.at == "docked" else 0)
        self._docked_press_m = scenario.dock.docked_press_m
        self.charging = False
        """Docked for at least dock.charge_delay_s."""
        self._rim_per_rad = scenario.vehicle.wheel_radius_m / h_s  # angle per tick -> rim speed
        self._prev_left_rad = self._prev_right_rad = 0.0
        self.rim_left_mps = self.rim_right_mps = 0.0
        """Encoder rim speeds over the latest substep [m/s] (nominal radius)."""

    def advanced(self, t_end_us: int, h_s: float, driving: bool) -> None:
        """After a plant piece of h_s [s] ending at t_end_us [us]: docked, charging, battery."""
        s = self.s
        if s.press_m >= self._docked_press_m or self.docked:
            docked = self.dock.docked(s.x_m, s.y_m, s.yaw_rad, s.press_m)
            if docked and not self.docked:
                self._docked_since_us = t_end_us
            elif not docked:
                self._docked_since_us = None
            self.docked = docked
            self.charging = (self._docked_since_us is not None
                             and t_end_us - self._docked_since_us >= self._charge_delay_us)
        self.battery.update(h_s, driving, self.charging)

    def at_grid(self) -> None:
        """At a grid time: the rim speeds over the substep from the wheel angles."""
        s = self.s
        k = self._rim_per_rad
        la, ra = s.left_angle_rad, s.right_angle_rad
        self.rim_left_mps = (la - self._prev_left_rad) * k
        self.rim_right_mps = (ra - self._prev_right_rad) * k
        self._prev_left_rad = la
        self._prev_right_rad = ra
