"""The reduced fault campaign (a few seeded runs per row) and the campaign's own honesty checks."""

from __future__ import annotations

import json

import pytest

import tools.campaign_rows as campaign_rows
from tools.campaign import DEFAULT_ROOT_SEED, CaseJob, run_baseline, run_case
from tools.campaign_rows import ROWS, Row
from tools.cli import main
from tools.faults_cmd import aggregate

MAX_TIME_S = 120.0


@pytest.fixture(scope="module")
def baselines() -> dict[tuple[str, str, int], object]:
    """Fault-free baselines of the reduced campaign's seeded cases, shared by the rows."""
    need: dict[tuple[str, str], int] = {}
    for row in ROWS.values():
        key = (row.vehicle, row.wire)
        need[key] = max(need.get(key, 0), row.reduced_runs)
    return {(veh, wire, i): run_baseline(CaseJob("baseline", i, veh, DEFAULT_ROOT_SEED,
                                                 MAX_TIME_S, wire=wire))
            for (veh, wire), n in need.items() for i in range(n)}


def _row_result(row: Row, baselines: dict) -> dict:
    verdicts = [run_case(CaseJob(row.key, i, row.vehicle, DEFAULT_ROOT_SEED, MAX_TIME_S,
                                 baselines[(row.vehicle, row.wire, i)], wire=row.wire))
                for i in range(row.reduced_runs)]
    return aggregate(row, verdicts, DEFAULT_ROOT_SEED)


@pytest.mark.parametrize("key", list(ROWS))
def test_reduced_campaign_row_passes(key: str, baselines: dict) -> None:
    result = _row_result(ROWS[key], baselines)
    print(f"\nrow {key}: {result['docked']}/{result['runs']} docked, fault seen "
          f"{result['happened']}, reaction seen {result['reacted']}, figures {result['figures']}")
    assert result["happened"] == result["runs"], result["failures"]
    assert result["reacted"] == result["runs"], result["failures"]
    assert result["passed"], result["failures"]


def test_every_baseline_docks_within_the_fault_free_bars(baselines: dict) -> None:
    for (vehicle, _wire, i), b in baselines.items():
        lateral, heading = (campaign_rows.CAR_BARS if vehicle == "ackermann"
                            else campaign_rows.LOSS_BARS)
        assert b.docked, (vehicle, i)
        assert b.final_lateral_error_m <= lateral and b.final_heading_error_deg <= heading


def test_a_fault_that_silently_did_nothing_fails_its_row(monkeypatch, baselines: dict) -> None:
    real = campaign_rows.faulted_run

    def without_fault(job, spec, *args, **kwargs):
        return real(job, "", *args, **kwargs)  # the "fault" is never injected

    monkeypatch.setattr(campaign_rows, "faulted_run", without_fault)
    for key in ("1", "2", "5"):
        row = ROWS[key]
        v = run_case(CaseJob(key, 0, row.vehicle, DEFAULT_ROOT_SEED, MAX_TIME_S,
                             baselines[(row.vehicle, row.wire, 0)]))
        assert v["docked"] and not v["happened"], key
        assert not aggregate(row, [v], DEFAULT_ROOT_SEED)["passed"], key


def test_an_exception_in_a_run_is_a_failed_run_not_a_crash(monkeypatch) -> None:
    def boom(job, spec, *args, **kwargs):
        raise RuntimeError("injected")

    monkeypatch.setattr(campaign_rows, "faulted_run", boom)
    v = run_case(CaseJob("2", 0, "diffdrive", DEFAULT_ROOT_SEED, MAX_TIME_S, None))
    assert not v["passed"] and "unhandled exception: RuntimeError: injected" in v["reason"]
    assert not aggregate(ROWS["2"], [v], DEFAULT_ROOT_SEED)["passed"]


def test_faults_command_json_and_report(capsys, tmp_path) -> None:
    report = tmp_path / "faults.md"
    code = main(["faults", "--rows", "3", "--runs", "1", "--json", "--report", str(report)])
    out = json.loads(capsys.readouterr().out)
    assert code == (0 if out["passed"] else 1)
    (row,) = out["rows"]
    assert {"fault", "runs", "docked", "passed", "safe_stops", "worst_lateral_error_m",
            "worst_heading_error_deg", "time_ratio_max", "happened", "reacted"} <= set(row)
    assert row["runs"] == 1 and row["key"] == "3"
    text = report.read_text()
    assert text.startswith("| row | fault |") and "| 3 | delay 40 +- 20 ms" in text
