"""The benchmarks' SIL rig: emulator + CAN link + controller wired as tools.sil wires them.

`SilRig.tick(t_s, dt_s)` is one SIL tick (emulator step, CAN read, controller step, CAN
write) for a FixedRateRunner on any Clock: a SimClock for lockstep figures, a PausableClock
(the MonotonicClock with its time stopped while a baseline runs in between) for the
real-time loop. Start pose: the scenario's, as the navigation prior (no seeded error).
"""

from __future__ import annotations

import math
import uuid

from bridge.bus import open_bus
from bridge.links import open_link
from controller.clock import Clock, MonotonicClock
from controller.step import ControllerConfig, DockingController
from controller.types import Measurements, Phase, Pose2D
from firmware_sim.scenario import default_scenario
from firmware_sim.vehicle import VehicleSim
from tools.controller_config import controller_config_from_scenario, nav_prior_from_scenario


def fresh_controller(cfg: ControllerConfig,
                     prior: tuple[Pose2D, float, float]) -> DockingController:
    """A DockingController of `cfg` at the navigation prior (pose, std_xy_m, std_yaw_rad),
    docking requested: the state a SIL run starts from."""
    ctrl = DockingController(cfg)
    ctrl.initialise_pose(*prior)
    ctrl.request_dock()
    return ctrl


class PausableClock:
    """A MonotonicClock whose time stands still between pause() and resume() (the Clock seam)."""

    def __init__(self) -> None:
        """Start at 0 s, running."""
        self._mono = MonotonicClock()
        self._paused_s = 0.0
        self._pause_at: float | None = None

    def now(self) -> float:
        """Running time [s]: wall time minus the paused spans."""
        return self._mono.now() - self._paused_s

    def sleep_until(self, t_s: float) -> None:
        """MonotonicClock.sleep_until (sleep, then busy tail) of the running time t_s [s]."""
        self._mono.sleep_until(t_s + self._paused_s)

    def pause(self) -> None:
        """Stop the running time."""
        self._pause_at = self._mono.now()

    def resume(self) -> None:
        """Let the running time go on from where pause() stopped it."""
        if self._pause_at is not None:
            self._paused_s += self._mono.now() - self._pause_at
            self._pause_at = None


class SilRig:
    """Emulator + CAN link + controller on `clock`: `tick(t_s, dt_s)` is tools.sil's tick.

    With `record`, `records` keeps every step's inputs (Measurements, t_s, dt_s) and `phases`
    its phase name, for replaying them into a fresh controller (`fresh_controller`).
    """

    def __init__(self, clock: Clock, rate_hz: float | None = None,
                 vehicle: str = "diffdrive", record: bool = False) -> None:
        """Build the default scenario's vehicle, link and controller (rate None: scenario's)."""
        scenario = default_scenario(vehicle)
        cfg = controller_config_from_scenario(scenario, rate_hz=rate_hz)
        channel = f"bench-rig-{uuid.uuid4().hex[:10]}"
        self.clock = clock
        self.rate_hz = cfg.rate_hz
        self.bus = open_bus(f"can:lockstep:{channel}")
        self.link = open_link(f"can:lockstep:{channel}", clock_now=self.clock.now, mode="poll")
        self.vehicle = VehicleSim(scenario, self.bus, seed=1)
        prior = nav_prior_from_scenario(scenario)
        st = scenario.start
        self.config = cfg
        self.prior = (Pose2D(st.x_m, st.y_m, math.radians(st.yaw_deg)), max(prior.std_m, 1e-3),
                      max(math.radians(prior.std_deg), 1e-3))
        """Navigation prior (pose_dock, std_xy_m, std_yaw_rad) the controller starts from."""
        self.ctrl = fresh_controller(cfg, self.prior)
        self.record = record
        self.records: list[tuple[Measurements, float, float]] = []
        self.phases: list[str] = []
        self.period_s = 1.0 / cfg.rate_hz
        self.docked_at_s: float | None = None
        """Time of the first DOCKED tick [s] (None until then)."""
        self.t_s = 0.0
        self._started = False

    def done(self, hold_after_dock_s: float = 1.0) -> bool:
        """True hold_after_dock_s [s] after docking (run_sil's end of a run)."""
        return self.docked_at_s is not None and self.t_s - self.docked_at_s >= hold_after_dock_s

    def tick(self, t_s: float, dt_s: float) -> None:
        """Emulator step, read, controller step, write: one SIL tick."""
        if self._started:
            self.vehicle.step(self.period_s)
        self._started = True
        meas = self.link.read(t_s)
        if self.record:
            self.records.append((meas, t_s, dt_s))
        out = self.ctrl.step(meas, t_s, dt_s)
        for cmd in out.commands:
            self.link.write(cmd)
        self.t_s = t_s
        if self.record:
            self.phases.append(out.telemetry.phase.name)
        if self.docked_at_s is None and out.telemetry.phase is Phase.DOCKED:
            self.docked_at_s = t_s

    def close(self) -> None:
        """Close the link and the bus."""
        self.link.close()
        self.bus.shutdown()
