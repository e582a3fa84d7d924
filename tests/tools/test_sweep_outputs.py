"""`dockpilot sweep` outputs: --runs-json rows, --plot summary PNG, and per-run seeding."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from firmware_sim.scenario import load_scenario
from tools.cli import main
from tools.sweep_cmd import SUMMARY_KEYS, make_jobs, randomise


def test_runs_json_rows_and_plot(tmp_path: Path, capsys) -> None:
    runs_json, png = tmp_path / "runs.jsonl", tmp_path / "sweep.png"
    # a 14 s limit stops the longer runs before they dock: the plot shows failures too
    rc = main(["sweep", "--runs", "4", "--seed", "3", "--max-time", "14", "--json",
               "--runs-json", str(runs_json), "--plot", str(png)])
    stats = json.loads(capsys.readouterr().out)
    rows = [json.loads(line) for line in runs_json.read_text().splitlines()]
    assert rc == (0 if stats["docked"] == 4 else 1)
    assert [r["index"] for r in rows] == [0, 1, 2, 3]
    assert sum(r["docked"] for r in rows) == stats["docked"]
    for r in rows:
        assert r["seed"] == 3 and r["spawn_key"] == [r["index"]] and r["vehicle"] == "diffdrive"
        assert 1.0 <= r["distance_m"] <= 6.0 and abs(r["bearing_deg"]) <= 60.0
        assert abs(r["heading_deg"]) <= 180.0
        assert set(SUMMARY_KEYS) <= set(r)
        assert r["sim_time_s"] <= 14.0 + 1e-9
    assert png.stat().st_size > 20_000  # a real picture, not an empty canvas


def test_a_runs_draws_depend_only_on_the_seed_and_its_index() -> None:
    base = load_scenario(None)
    short, long = make_jobs(base, 5, 3, 90.0), make_jobs(base, 5, 8, 90.0)
    for a, b in zip(short, long, strict=False):
        assert a.index == b.index
        assert randomise(base, a.seed_seq)[1:] == randomise(base, b.seed_seq)[1:]
    draws = [randomise(base, j.seed_seq)[2]["distance_m"] for j in long]
    assert len(set(draws)) == len(draws)
    other = make_jobs(base, 6, 3, 90.0)
    assert randomise(base, other[0].seed_seq)[1] != randomise(base, short[0].seed_seq)[1]
    # the documented recipe: run i of seed S is SeedSequence(S, spawn_key=(i,))
    recipe = np.random.SeedSequence(5, spawn_key=(2,))
    assert randomise(base, recipe)[1:] == randomise(base, long[2].seed_seq)[1:]
