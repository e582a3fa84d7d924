"""Bad input everywhere a user reaches: exit code 2, exactly one line on stderr, no traceback.

Table-driven, run in-process through tools.cli.main (stderr captured, ResourceWarnings recorded)
and, for one, as a real subprocess. `{tmp}` in an argument is the test's tmp_path; scenario
files are written there from the TOML text of the case.
"""

from __future__ import annotations

import gc
import subprocess
import sys
import warnings
from pathlib import Path
from typing import NamedTuple

import pytest

from tools.cli import main


class Case(NamedTuple):
    """argv (with {tmp}), the text the one-line message must contain, optional scenario TOML."""

    argv: tuple[str, ...]
    expect: str
    toml: str | None = None


def scen(toml: str, expect: str, cmd: str = "sim") -> Case:
    """A scenario-file case: `dockpilot CMD --scenario {tmp}/s.toml` with this TOML text."""
    return Case((cmd, "--scenario", "{tmp}/s.toml"), expect, toml)


SIM = ("sim", "--log", "none", "--plot", "none")

CASES: dict[str, Case] = {
    # ---- scenario files: missing, unreadable, not TOML, keys, types, values, cross-checks
    "scenario missing file": Case((*SIM, "--scenario", "{tmp}/nope.toml"), "no such file"),
    "scenario is a directory": Case((*SIM, "--scenario", "{tmp}"), "cannot be read"),
    "scenario not TOML": scen("this is [not toml", "not valid TOML"),
    "scenario not UTF-8": scen("\udcff\udcfe = 1", "not valid TOML"),
    "scenario unknown section": scen("[wheels]\nn = 4\n", "unknown key wheels"),
    "scenario unknown key": scen("[vehicle]\nfoo = 1\n", "vehicle.foo"),
    "scenario string for number": scen('[vehicle]\nmass_kg = "heavy"\n', "vehicle.mass_kg"),
    "scenario negative mass": scen("[vehicle]\nmass_kg = -1.0\n", "vehicle.mass_kg"),
    "scenario NaN": scen("[vehicle]\nmass_kg = nan\n", "vehicle.mass_kg"),
    "scenario inf": scen("[start]\nx_m = inf\n", "start.x_m"),
    "scenario bool for number": scen("[vehicle]\nmass_kg = true\n", "vehicle.mass_kg"),
    "scenario float for int": scen("[vehicle]\nticks_per_rev = 1.5\n", "vehicle.ticks_per_rev"),
    "scenario bad choice": scen('[vehicle]\ntype = "tank"\n', "vehicle.type"),
    "scenario section not a table": scen("vehicle = 3\n", "vehicle = 3"),
    "scenario slope not an array": scen("[floor]\nslope = 1\n", "floor.slope"),
    "scenario slope inverted": scen("[[floor.slope]]\nx_min_m = 2.0\nx_max_m = 1.0\n",
                                    "floor.slope[0]"),
    "scenario battery cross-check": scen("[battery]\nstart_v = 30.0\n", "battery.start_v"),
    "scenario sensor rate above substep": scen("[sensors.imu]\nrate_hz = 500.0\n",
                                               "sensors.imu.rate_hz"),
    "scenario outlier range inverted": scen(
        "[sensors.dock]\noutlier_min_m = 0.05\noutlier_max_m = 0.01\n", "outlier_min_m"),
    "scenario fault rate > 1": scen("[faults]\nloss = 2.0\n", "faults.loss"),
    "scenario fault bad sensor": scen('[faults]\nfreeze = "gyro@1:2"\n', "gyro"),
    "scenario fault bad window": scen('[faults]\nbusoff = "5"\n', "START:DURATION"),
    "scenario fault negative time": scen('[faults]\noutage = "-1:2"\n', "faults.outage"),
    "scenario fault estop not a time": scen('[faults]\nestop = "soon"\n', "faults.estop"),
    "scenario fault list of numbers": scen("[faults]\ndock_blackout = [1, 2]\n",
                                           "faults.dock_blackout"),
    "scenario controller not a table": scen("controller = 5\n", "controller"),
    "scenario controller rate 0": scen("[controller]\nrate_hz = 0.0\n", "rate_hz"),
    "scenario controller rate NaN": scen("[controller]\nrate_hz = nan\n", "rate_hz"),
    "scenario controller unknown key": scen("[controller]\nfoo = 1\n", "controller.foo"),
    "scenario estimator unknown key": scen("[controller.estimator]\nfoo = 1\n", "foo"),
    "scenario via sweep": scen("[vehicle]\nmass_kg = -5.0\n", "vehicle.mass_kg", "sweep"),
    "scenario via run": Case(("run", "--link", "can:virtual:x", "--scenario", "{tmp}/s.toml"),
                             "vehicle.mass_kg", "[vehicle]\nmass_kg = -5.0\n"),
    "scenario via emulate": Case(("emulate", "--scenario", "{tmp}/nope.toml"), "no such file"),
    "scenario via emulate faults": Case(("emulate", "--scenario", "{tmp}/s.toml"),
                                                   "faults.dup", "[faults]\ndup = -0.5\n"),
    # ---- top level
    "no command": Case((), "COMMAND is required"),
    "unknown command": Case(("fly",), "invalid choice"),
    # ---- sim options
    "sim seed not an int": Case((*SIM, "--seed", "abc"), "--seed"),
    "sim unknown vehicle": Case((*SIM, "--vehicle", "tank"), "--vehicle"),
    "sim rate 0": Case((*SIM, "--rate", "0"), "rate_hz"),
    "sim rate NaN": Case((*SIM, "--rate", "nan"), "rate_hz"),
    "sim max-time negative": Case((*SIM, "--max-time", "-1"), "--max-time"),
    "sim max-time inf": Case((*SIM, "--max-time", "inf"), "--max-time"),
    "sim faults not a number": Case((*SIM, "--faults", "loss=abc"), "faults.loss"),
    "sim faults not KEY=VALUE": Case((*SIM, "--faults", "loss"), "KEY=VALUE"),
    "sim faults unknown key": Case((*SIM, "--faults", "bogus=1"), "faults.bogus"),
    "sim faults freeze syntax": Case((*SIM, "--faults", "freeze=encoder"), "SENSOR@"),
    "sim faults jitter NaN": Case((*SIM, "--faults", "jitter=nan"), "faults.jitter"),
    "sim cycles negative": Case((*SIM, "--cycles", "-1"), "--cycles"),
    "sim unknown bus": Case((*SIM, "--bus", "magic"), "--bus"),
    "sim can-log not writable": Case((*SIM, "--can-log", "/etc/passwd/x.log"), "/etc/passwd"),
    # ---- sweep options
    "sweep runs 0": Case(("sweep", "--runs", "0"), "--runs"),
    "sweep workers 0": Case(("sweep", "--runs", "1", "--workers", "0"), "--workers"),
    "sweep workers text": Case(("sweep", "--runs", "1", "--workers", "x"), "--workers"),
    "sweep dask address": Case(("sweep", "--runs", "1", "--dask", "nonsense"), "--dask"),
    "sweep seed negative": Case(("sweep", "--seed", "-1"), "--seed"),
    "sweep max-time NaN": Case(("sweep", "--max-time", "nan"), "--max-time"),
    "sweep faults out of range": Case(("sweep", "--runs", "1", "--faults", "loss=5"),
                                      "faults.loss"),
    "sweep plot not png": Case(("sweep", "--runs", "1", "--plot", "x.jpg"), "--plot"),
    "sweep runs-json not writable": Case(
        ("sweep", "--runs", "1", "--runs-json", "/etc/passwd/x.jsonl"), "--runs-json"),
    # ---- faults options
    "faults runs 0": Case(("faults", "--runs", "0"), "--runs"),
    "faults unknown row": Case(("faults", "--rows", "99"), "--rows"),
    "faults empty rows": Case(("faults", "--rows", ","), "--rows"),
    "faults workers 0": Case(("faults", "--workers", "0"), "--workers"),
    "faults seed negative": Case(("faults", "--seed", "-3"), "--seed"),
    "faults report folder missing": Case(("faults", "--rows", "1", "--report",
                                          "{tmp}/no/such/dir/x.md"), "--report"),
    "faults max-time 0": Case(("faults", "--max-time", "0"), "--max-time"),
    "faults unknown wire": Case(("faults", "--wire", "rs485"), "--wire"),
    # ---- run options and link strings
    "run without link": Case(("run",), "--link"),
    "run link not a scheme": Case(("run", "--link", "bogus"), "link"),
    "run link unknown interface": Case(("run", "--link", "can:nosuch:x"), "nosuch"),
    "run link remote without URL": Case(("run", "--link", "can:remote:nourl"), "ws://"),
    "run link missing channel": Case(("run", "--link", "can:socketcan"), "missing channel"),
    "run link bad query": Case(("run", "--link", "can:virtual:x?bitrate"), "option string"),
    # ---- MAVLink signing key files and dock database files
    "signing key missing": Case(("run", "--link", "mavlink:udpin:127.0.0.1:0",
                                 "--signing-key-file", "{tmp}/none.key"), "--signing-key-file"),
    "signing key too short": Case(("run", "--link", "mavlink:udpin:127.0.0.1:0",
                                   "--signing-key-file", "{tmp}/s.toml"), "32 raw bytes",
                                  "short"),
    "signing key not hex": Case(("run", "--link", "mavlink:udpin:127.0.0.1:0",
                                 "--signing-key-file", "{tmp}/s.toml"), "64 hex", "zz" * 32),
    "signing key and passphrase": Case(("run", "--link", "mavlink:udpin:127.0.0.1:0",
                                        "--signing-key-file", "{tmp}/s.toml",
                                        "--signing-passphrase", "x"), "give one of them", "k"),
    "dock db missing": Case(("run", "--link", "mavlink:udpin:127.0.0.1:0", "--dock-db",
                             "{tmp}/none.toml"), "--dock-db"),
    "dock db not TOML": Case(("run", "--link", "mavlink:udpin:127.0.0.1:0", "--dock-db",
                              "{tmp}/s.toml"), "not valid TOML", "not toml ["),
    "dock db entry without position": Case(("run", "--link", "mavlink:udpin:127.0.0.1:0",
                                            "--dock-db", "{tmp}/s.toml"), "north_m",
                                           '[[dock]]\nid = "a"\n'),
    "dock db unknown dock": Case(("run", "--link", "mavlink:udpin:127.0.0.1:0", "--dock-db",
                                  "{tmp}/s.toml", "--dock", "b"), "--dock='b'",
                                 '[[dock]]\nid = "a"\nnorth_m = 1.0\neast_m = 2.0\n'
                                 'yaw_deg = 0.0\n'),
    "dock local two numbers": Case(("run", "--link", "mavlink:udpin:127.0.0.1:0",
                                    "--dock-local", "1,2"), "--dock-local"),
    "run start-pose two numbers": Case(("run", "--link", "can:virtual:x", "--start-pose",
                                        "1,2"), "--start-pose"),
    "run start-pose text": Case(("run", "--link", "can:virtual:x", "--start-pose", "a,b,c"),
                                "--start-pose"),
    "run wait-s 0": Case(("run", "--link", "can:virtual:x", "--wait-s", "0"), "--wait-s"),
    "run wait-s NaN": Case(("run", "--link", "can:virtual:x", "--wait-s", "nan"), "--wait-s"),
    "run prior-std inf": Case(("run", "--link", "can:virtual:x", "--prior-std", "inf"),
                              "--prior-std"),
    "run rate 5000": Case(("run", "--link", "can:virtual:x", "--rate", "5000"), "rate_hz"),
    # ---- emulate options
    "emulate link not a scheme": Case(("emulate", "--link", "bogus"), "bogus"),
    "emulate bad faults": Case(("emulate", "--faults", "loss=x"), "faults.loss"),
    "emulate rate 0": Case(("emulate", "--link", "can:virtual:e", "--rate", "0"), "rate"),
    "emulate unknown start": Case(("emulate", "--link", "can:virtual:e", "--start", "dock"),
                                  "--start"),
    "sim unknown start": Case((*SIM, "--start", "parked"), "--start"),
    "scenario unknown start at": scen('[start]\nat = "charging"\n', "start.at"),
    # ---- track options and course files
    "track unknown course": Case(("track", "--course", "nothing", "--speed", "1"), "nothing"),
    "track missing csv": Case(("track", "--course", "{tmp}/none.csv", "--speed", "1"),
                              "none.csv"),
    "track speed NaN": Case(("track", "--course", "scurve", "--speed", "nan"), "--speed"),
    "track speed 0": Case(("track", "--course", "scurve", "--speed", "0"), "--speed"),
    "track dt 0": Case(("track", "--course", "scurve", "--speed", "1", "--dt", "0"), "dt"),
    # ---- log files given to analyze
    "analyze missing log": Case(("analyze", "{tmp}/none.mcap"), "no such file"),
    "analyze log is a directory": Case(("analyze", "{tmp}"), "not a file"),
    "analyze unknown log format": Case(("analyze", "{tmp}/s.toml"), "unknown log format",
                                       "garbage\n"),
    # ---- DBC path
    "can-load missing dbc": Case(("can-load", "--dbc", "{tmp}/none.dbc"), "--dbc"),
    "can-load dbc is garbage": Case(("can-load", "--dbc", "{tmp}/s.toml"), "--dbc",
                                    "this is not a DBC file\n"),
    "can-load unknown schedule": Case(("can-load", "--schedule", "bogus"), "--schedule"),
}


def _argv(case: Case, tmp: Path) -> list[str]:
    if case.toml is not None:
        (tmp / "s.toml").write_bytes(case.toml.encode("utf-8", "surrogateescape"))
    return [a.replace("{tmp}", str(tmp)) for a in case.argv]


def test_the_table_covers_at_least_60_bad_inputs() -> None:
    assert len(CASES) >= 60


@pytest.mark.parametrize("name", list(CASES))
def test_bad_input_is_one_line_and_exit_2(name: str, tmp_path: Path,
                                         capsys: pytest.CaptureFixture[str]) -> None:
    case = CASES[name]
    argv = _argv(case, tmp_path)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", ResourceWarning)
        try:
            code = main(argv)
        except SystemExit as exc:  # argparse's own errors
            code = exc.code
        gc.collect()
    err = capsys.readouterr().err
    lines = [line for line in err.splitlines() if line.strip()]
    assert code == 2, (name, code, err)
    assert len(lines) == 1, (name, err)
    assert "Traceback" not in err
    assert case.expect in lines[0], (name, lines[0])
    leaks = [str(w.message) for w in caught if issubclass(w.category, ResourceWarning)]
    assert not leaks, leaks


@pytest.mark.parametrize("name", ["run link unknown interface"])
def test_bad_input_in_a_real_process(name: str, tmp_path: Path) -> None:
    """As a user runs it: a new interpreter, ResourceWarnings shown (-X dev), one stderr line."""
    argv = _argv(CASES[name], tmp_path)
    proc = subprocess.run([sys.executable, "-X", "dev", "-c",
                           "import sys; from tools.cli import main; sys.exit(main(sys.argv[1:]))",
                           *argv], capture_output=True, text=True, timeout=120,
                          cwd=Path(__file__).resolve().parents[2])
    lines = [line for line in proc.stderr.splitlines() if line.strip()]
    assert proc.returncode == 2, proc.stderr
    assert len(lines) == 1 and "Traceback" not in proc.stderr, proc.stderr
    assert "ResourceWarning" not in proc.stderr
