"""firmware_sim: the software-in-the-loop vehicle emulator (never imports controller).

    scenario   the scenario schema (one place), TOML loading/validation, fault SPEC parsing
    plant      differential drive (5.16) and Ackermann (5.14/5.15 + 5.8) plants, dock, slopes
    sensors    encoders, IMU, dock camera, steering feedback, battery
    firmware   the emulated ECU: E2E-checked commands, watchdog, e-stop, limits, status flags
    faults     frame faults: loss, corruption, delay/jitter, duplication, reordering, bus-off
    rng        one seed -> one numpy Generator per random source (drawn in blocks)
    vehicle    VehicleSim: the lockstep API (step(dt_s), t_s, truth, tap) on a python-can bus
    realtime   the fixed-rate loop behind `dockpilot emulate`

Typical lockstep use::

    from firmware_sim.scenario import load_scenario
    from firmware_sim.vehicle import VehicleSim
    sim = VehicleSim(load_scenario("examples/default_diffdrive.toml"), bus, seed=1)
    sim.step(0.01); sim.truth
"""
