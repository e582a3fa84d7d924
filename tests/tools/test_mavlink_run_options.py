"""tools.run_mavlink: --dock-local, the dock database, signing options, CAN/MAVLink checks."""

from __future__ import annotations

import argparse
import math

import pytest

from firmware_sim.scenario import load_scenario
from tools import run_mavlink


def _args(*argv: str) -> argparse.Namespace:
    p = argparse.ArgumentParser()
    p.add_argument("--link", default="mavlink:tcp:127.0.0.1:5760")
    run_mavlink.configure(p)
    return p.parse_args(list(argv))


DB = """
[[dock]]
id = "garage"
north_m = 12.0
east_m = -5.0
yaw_deg = 60.0
fiducial_id = 7
fiducial_x_m = 0.4

[[dock]]
id = "shed"
north_m = -3.0
east_m = 4.5
yaw_deg = -90.0
"""


def test_dock_local_and_defaults() -> None:
    sc = load_scenario(None)
    entry = run_mavlink.dock_for(_args("--dock-local", "1.5,-2,90"), sc)
    dock = entry.dock_ned
    assert (dock.north_m, dock.east_m) == (1.5, -2.0)
    assert dock.yaw_ned_rad == pytest.approx(math.pi / 2)
    assert entry.fiducial_x_m == sc.dock.fiducial_x_m and entry.fiducial_id is None
    entry = run_mavlink.dock_for(_args(), sc)  # the scenario's [autopilot] dock pose
    assert entry.dock_ned.north_m == sc.autopilot.dock_north_m


def test_dock_database(tmp_path) -> None:
    db = tmp_path / "docks.toml"
    db.write_text(DB)
    sc = load_scenario(None)
    entry = run_mavlink.dock_for(_args("--dock-db", str(db), "--dock", "garage"), sc)
    assert (entry.dock_ned.north_m, entry.dock_ned.east_m) == (12.0, -5.0)
    assert (entry.fiducial_id, entry.fiducial_x_m) == (7, 0.4)
    opts, dock = run_mavlink.link_options(_args("--dock-db", str(db), "--dock", "garage"), sc)
    assert opts["fiducial_id"] == 7 and opts["fiducial_dock"].x_m == 0.4 and dock.east_m == -5.0
    entry = run_mavlink.load_dock_db(str(db), "shed")
    assert entry.dock_ned.yaw_ned_rad == pytest.approx(-math.pi / 2)
    assert entry.fiducial_id is None and entry.fiducial_x_m is None


@pytest.mark.parametrize("argv,match", [
    (("--dock-local", "1,2"), r"--dock-local='1,2': expected N,E,YAW_DEG"),
    (("--dock-local", "1,2,3", "--dock-db", "x.toml"), "give one of them"),
    (("--dock", "garage",), "needs --dock-db"),
    (("--dock-db", "DB", "--dock", "attic"), "--dock='attic': not in --dock-db"),
    (("--dock-db", "DB",), "--dock: required with --dock-db"),
    (("--dock-db", "missing.toml",), "cannot read it"),
])
def test_dock_option_errors_name_the_option(tmp_path, argv, match) -> None:
    db = tmp_path / "docks.toml"
    db.write_text(DB)
    argv = tuple(str(db) if a == "DB" else a for a in argv)
    with pytest.raises(ValueError, match=match):
        run_mavlink.dock_for(_args(*argv), load_scenario(None))


def test_bad_dock_entry(tmp_path) -> None:
    db = tmp_path / "bad.toml"
    db.write_text('[[dock]]\nid = "a"\nnorth_m = "x"\neast_m = 0\nyaw_deg = 0\n')
    with pytest.raises(ValueError, match="dock 'a' north_m='x': expected a number"):
        run_mavlink.load_dock_db(str(db), None)


def test_signing_options(tmp_path) -> None:
    assert run_mavlink.signer_for(_args()) is None
    s = run_mavlink.signer_for(_args("--signing-passphrase", "abc"))
    assert len(s.key) == 32 and s.timestamp_path is None
    key = tmp_path / "k.key"
    key.write_bytes(bytes(range(32)))
    s = run_mavlink.signer_for(_args("--signing-key-file", str(key)))
    assert s.key == bytes(range(32)) and str(s.timestamp_path).endswith("k.key.timestamp")
    with pytest.raises(ValueError, match="give one of them"):
        run_mavlink.signer_for(_args("--signing-key-file", str(key), "--signing-passphrase", "a"))


def test_mavlink_options_refused_on_a_can_link() -> None:
    args = _args("--link", "can:virtual:x", "--tlog", "out.tlog")
    with pytest.raises(ValueError, match="--tlog: only for MAVLink links"):
        run_mavlink.reject_mavlink_options_on_can(args)
    run_mavlink.reject_mavlink_options_on_can(_args("--link", "can:virtual:x"))
