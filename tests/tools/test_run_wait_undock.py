"""`dockpilot run` with no vehicle answering gives up after --wait-s (exit 1, says what it never
heard), with and without --undock; and `sim --cycles` runs dock/undock cycles."""

from __future__ import annotations

import json
import uuid

from tools.cli import main


def test_run_gives_up_when_no_vehicle_answers(capsys) -> None:
    link = f"can:virtual:silent-{uuid.uuid4().hex[:8]}"
    code = main(["run", "--link", link, "--wait-s", "0.3", "--json"])
    out = json.loads(capsys.readouterr().out)
    assert code == 1 and not out["docked"]
    assert out["reason"] == (f"no vehicle answered within 0.3 s on {link}: never received "
                             "odometry, imu, status")


def test_run_undock_gives_up_when_no_vehicle_answers(capsys) -> None:
    link = f"can:virtual:silent-{uuid.uuid4().hex[:8]}"
    code = main(["run", "--undock", "--link", link, "--wait-s", "0.3", "--json"])
    out = json.loads(capsys.readouterr().out)
    assert code == 1 and not out["undocked"]
    assert "never received odometry, imu, status" in out["reason"]


def test_sim_cycles_dock_and_undock_in_one_run(capsys) -> None:
    code = main(["sim", "--cycles", "2", "--log", "none", "--plot", "none", "--json"])
    out = json.loads(capsys.readouterr().out)
    assert code == 0 and out["docked"]
    assert [(c["docked"], c["undocked"]) for c in out["cycles"]] == [(True, True)] * 2
    for c in out["cycles"]:
        assert c["final_lateral_error_m"] <= 0.005 and c["final_heading_error_deg"] <= 0.5
