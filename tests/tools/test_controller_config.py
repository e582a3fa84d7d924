"""tools.controller_config: scenario [controller] table -> ControllerConfig (output stage too)."""

from __future__ import annotations

import pytest

from firmware_sim.scenario import scenario_from_dict
from tools.controller_config import ConfigError, controller_config_from_scenario


def test_output_stage_defaults_by_vehicle_and_can_be_chosen() -> None:
    dd = controller_config_from_scenario(scenario_from_dict({}))
    assert dd.output_stage == "wheels" and dd.streams_required == ("odometry", "imu", "status")
    car = controller_config_from_scenario(scenario_from_dict({"vehicle": {"type": "ackermann"}}))
    assert car.output_stage == "ackermann" and "steering" in car.streams_required
    twist = controller_config_from_scenario(scenario_from_dict({}), output="twist")
    assert twist.output_stage == "twist" and "odometry" not in twist.streams_required
    table = {"controller": {"output": "twist", "required_streams": ["imu", "status"],
                            "mission": {"max_retries": 1}}}
    cfg = controller_config_from_scenario(scenario_from_dict(table))
    assert cfg.streams_required == ("imu", "status") and cfg.mission.max_retries == 1


@pytest.mark.parametrize(("table", "text"), [
    ({"rate_hz": 5000.0}, "controller: rate_hz=5000.0: expected a number in [1, 1000]"),
    ({"output": "wheels2"}, "output='wheels2'"),
    ({"mission": {"max_retries": -1}}, "controller.mission: max_retries=-1: expected an integer"),
    ({"mission": {"car_final_law": "magic"}}, "car_final_law='magic': expected one of 'axis'"),
    ({"sonar": 1}, "controller.sonar: unknown key"),
])
def test_bad_keys_and_values_name_the_key_the_value_and_the_range(table, text) -> None:
    with pytest.raises(ConfigError) as info:
        controller_config_from_scenario(scenario_from_dict({"controller": table}))
    assert text in str(info.value)


def test_can_stream_ages_are_ten_periods_of_each_streams_rate() -> None:
    """VEH_STATUS at 10 Hz: 1.0 s; ODOM / IMU / STEER_FB at 100 Hz: 0.1 s; a slower stream
    gets a longer age; the [controller] tables still override; MAVLink keeps its own."""
    cfg = controller_config_from_scenario(scenario_from_dict({}))
    est = cfg.estimator
    assert cfg.status_max_age_s == pytest.approx(1.0)
    assert (est.max_age_odometry_s, est.max_age_imu_s, est.max_age_steering_s) == (
        pytest.approx(0.1), pytest.approx(0.1), pytest.approx(0.1))
    slow = controller_config_from_scenario(scenario_from_dict(
        {"sensors": {"status": {"rate_hz": 2.0}, "imu": {"rate_hz": 50.0}}}))
    assert slow.status_max_age_s == pytest.approx(5.0)
    assert slow.estimator.max_age_imu_s == pytest.approx(0.2)
    fixed = controller_config_from_scenario(scenario_from_dict(
        {"controller": {"status_max_age_s": 0.7, "estimator": {"max_age_imu_s": 0.3}}}))
    assert fixed.status_max_age_s == 0.7 and fixed.estimator.max_age_imu_s == 0.3
    twist = controller_config_from_scenario(scenario_from_dict({}), output="twist")
    assert twist.status_max_age_s == 1.5 and twist.estimator.max_age_imu_s == 0.5
