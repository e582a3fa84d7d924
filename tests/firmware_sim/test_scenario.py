"""Scenario files: defaults, validation errors naming key/value/range, [controller] passthrough."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from firmware_sim.scenario import (
    DEFAULT_SCENARIO_PATHS,
    FaultSpec,
    FreezeEvent,
    GlitchEvent,
    Scenario,
    ScenarioError,
    Window,
    default_scenario,
    load_scenario,
    parse_fault_spec,
    scenario_from_dict,
    schema_table,
    with_faults,
    with_vehicle_type,
)

BRIEF_SPEC = ("loss=0.05,dup=0.01,corrupt=0.001,delay=0.005,jitter=0.002,reorder=0.01,"
              "busoff=10.0:0.5,freeze=imu@20:5,encoder_glitch=left@12,dock_blackout=30:4")


def test_example_files_equal_the_built_in_defaults() -> None:
    """examples/default_*.toml are the built-in defaults (diff drive and Ackermann)."""
    assert load_scenario(DEFAULT_SCENARIO_PATHS["diffdrive"]) == Scenario()
    assert load_scenario(None) == Scenario()
    assert load_scenario(DEFAULT_SCENARIO_PATHS["ackermann"]) == default_scenario("ackermann")
    assert load_scenario(None, "ackermann").vehicle.type == "ackermann"


def test_unknown_key_is_refused_naming_key_and_value() -> None:
    """An unknown key names itself, its value and the allowed keys."""
    with pytest.raises(ScenarioError, match=r"unknown key vehicle\.wheel_radiu = 0\.1.*allowed"):
        scenario_from_dict({"vehicle": {"wheel_radiu": 0.1}})
    with pytest.raises(ScenarioError, match=r"unknown key sensors\.lidar"):
        scenario_from_dict({"sensors": {"lidar": {}}})
    with pytest.raises(ScenarioError, match=r"unknown key weather"):
        scenario_from_dict({"weather": "rain"})


def test_out_of_range_value_is_refused_naming_key_value_and_range() -> None:
    """Out-of-range: the message names the key, the value and [lo, hi]."""
    with pytest.raises(ScenarioError, match=r"vehicle\.track_width_m = 9\.0 is out of range; "
                                            r"allowed \[0\.05, 5\.0\]"):
        scenario_from_dict({"vehicle": {"track_width_m": 9.0}})
    with pytest.raises(ScenarioError, match=r"sensors\.dock\.fov_half_deg = 120"):
        scenario_from_dict({"sensors": {"dock": {"fov_half_deg": 120}}})
    with pytest.raises(ScenarioError, match=r"vehicle\.type = 'tank'.*'diffdrive'"):
        scenario_from_dict({"vehicle": {"type": "tank"}})
    with pytest.raises(ScenarioError, match=r"vehicle\.ticks_per_rev = 10\.5: expected an integer"):
        scenario_from_dict({"vehicle": {"ticks_per_rev": 10.5}})
    with pytest.raises(ScenarioError, match=r"start\.x_m = 'far': expected a number"):
        scenario_from_dict({"start": {"x_m": "far"}})
    with pytest.raises(ScenarioError, match=r"floor\.slope\[1\]\.grade_deg = 45"):
        scenario_from_dict({"floor": {"slope": [{"grade_deg": 2.0}, {"grade_deg": 45.0}]}})
    with pytest.raises(ScenarioError, match=r"vehicle\.cg_to_rear_m = 0\.9 is out of range"):
        scenario_from_dict({"vehicle": {"cg_to_rear_m": 0.9, "wheelbase_m": 0.6}})


def test_controller_table_passes_through_untouched() -> None:
    """[controller] is the controller side's: any content, kept as is."""
    table = {"k_rho": 3.0, "pose_regulator": {"law": "nonlinear", "gains": [1, 2, 3]}}
    s = scenario_from_dict({"controller": table, "vehicle": {"type": "ackermann"}})
    assert s.controller == table


def test_file_errors_name_the_file(tmp_path: Path) -> None:
    """Errors from a file carry the path; bad TOML is reported as such."""
    p = tmp_path / "bad.toml"
    p.write_text("[vehicle]\nmass_kg = -1.0\n")
    with pytest.raises(ScenarioError, match=r"bad\.toml: vehicle\.mass_kg = -1\.0"):
        load_scenario(p)
    p.write_text("[vehicle\n")
    with pytest.raises(ScenarioError, match="not valid TOML"):
        load_scenario(p)


def test_fault_spec_from_the_brief_parses() -> None:
    """The CLI SPEC example of the brief parses into every fault kind."""
    s = with_faults(Scenario(), BRIEF_SPEC)
    f = s.faults
    assert (f.loss, f.dup, f.corrupt, f.delay, f.jitter, f.reorder) == (
        0.05, 0.01, 0.001, 0.005, 0.002, 0.01)
    assert f.busoff == (Window(10.0, 0.5),)
    assert f.freeze == (FreezeEvent("imu", Window(20.0, 5.0)),)
    assert f.encoder_glitch == (GlitchEvent("left", 12.0, 1000),)
    assert f.dock_blackout == (Window(30.0, 4.0),)


def test_fault_spec_errors_and_merge() -> None:
    """Bad SPECs name the key; CLI keys override the scenario's, others are kept."""
    with pytest.raises(ScenarioError, match=r"faults\.loss = 1\.5 is out of range"):
        parse_fault_spec("loss=1.5")
    with pytest.raises(ScenarioError, match=r"sensor 'lidar' not one of"):
        parse_fault_spec("freeze=lidar@1:2")
    with pytest.raises(ScenarioError, match=r"unknown key faults\.lag"):
        parse_fault_spec("lag=0.1")
    with pytest.raises(ScenarioError, match=r"faults\.busoff = '10': expected 'START:DURATION'"):
        parse_fault_spec("busoff=10")
    with pytest.raises(ScenarioError, match=r"faults\.loss = 'lots': expected a number"):
        parse_fault_spec("loss=lots")
    base = scenario_from_dict({"faults": {"loss": 0.1, "freeze": ["imu@1:1", "dock@2:1"]}})
    merged = with_faults(base, "dup=0.2,freeze=encoder@5:1")
    assert merged.faults.loss == 0.1 and merged.faults.dup == 0.2
    assert merged.faults.freeze == (FreezeEvent("encoder", Window(5.0, 1.0)),)
    assert base.faults.freeze[1] == FreezeEvent("dock", Window(2.0, 1.0))
    assert with_faults(base, "").faults == base.faults
    toml_events = scenario_from_dict({"faults": {"encoder_glitch": "both@3:-200"}})
    assert toml_events.faults.encoder_glitch == (GlitchEvent("both", 3.0, -200),)


def test_with_vehicle_type_validates() -> None:
    """Switching the vehicle type is validated like the file value."""
    assert with_vehicle_type(Scenario(), "ackermann").vehicle.type == "ackermann"
    with pytest.raises(ScenarioError, match="vehicle.type = 'boat'"):
        with_vehicle_type(Scenario(), "boat")


def _numeric_rows() -> list[tuple[str, str, float, float]]:
    rows = []
    for key, typ, _default, allowed, _doc in schema_table():
        if typ in ("float", "int") and "[]" not in key:
            lo, hi = (float(x) for x in allowed.strip("[]").split(","))
            rows.append((key, typ, lo, hi))
    return rows


def _table_for(key: str, value: object) -> dict:
    parts = key.split(".")
    table: dict = {}
    cur = table
    for p in parts[:-1]:
        cur = cur.setdefault(p, {})
    cur[parts[-1]] = value
    return table


@settings(max_examples=60, deadline=None)
@given(row=st.sampled_from(_numeric_rows()), excess=st.floats(1e-3, 1e6))
def test_every_numeric_key_refuses_values_beyond_its_range(
    row: tuple[str, str, float, float], excess: float
) -> None:
    """For every numeric key in the schema, a value above hi or below lo is refused by name."""
    key, typ, lo, hi = row
    for bad in (hi + excess, lo - excess):
        value: float = bad if typ == "float" else (math.ceil(bad) if bad > hi else math.floor(bad))
        with pytest.raises(ScenarioError, match=key.replace(".", r"\.")):
            scenario_from_dict(_table_for(key, value))


def test_schema_table_lists_every_key_with_a_default_and_range() -> None:
    """The schema is one table: each row has a key, a type, a default and an allowed range."""
    rows = schema_table()
    keys = [r[0] for r in rows]
    assert len(keys) == len(set(keys)) > 80
    for key in ("vehicle.track_width_m", "sensors.dock.outlier_prob", "faults.busoff",
                "start.yaw_deg", "floor.slope[].grade_deg", "controller"):
        assert key in keys
    assert all(r[3] for r in rows)


def test_scenario_is_frozen() -> None:
    """Scenarios are frozen values."""
    with pytest.raises(dataclasses.FrozenInstanceError):
        Scenario().vehicle.mass_kg = 3.0  # type: ignore[misc]
    assert FaultSpec().frame_faults_active() is False


def test_sensor_rates_above_the_firmware_tick_rate_are_refused() -> None:
    """The firmware samples once per substep: a 200 Hz IMU needs sim.substep_s <= 5 ms."""
    assert Scenario().sim.substep_s == 0.01
    with pytest.raises(ScenarioError, match=r"sensors\.imu\.rate_hz = 200\.0 is out of range; "
                                            r"allowed \[1, 1/sim\.substep_s = 100\]"):
        scenario_from_dict({"sensors": {"imu": {"rate_hz": 200.0}}})
    fast = scenario_from_dict({"sim": {"substep_s": 0.005}, "sensors": {"imu": {"rate_hz": 200}}})
    assert fast.sensors.imu.rate_hz == 200.0
    with pytest.raises(ScenarioError, match=r"sensors\.status\.rate_hz = 1000\.0"):
        scenario_from_dict({"sim": {"substep_s": 0.002}, "sensors": {"status": {"rate_hz": 1000}}})
