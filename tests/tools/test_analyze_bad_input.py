"""40 corrupted or truncated logs: `dockpilot analyze` says what is wrong in one line on
stderr and exits 2, never with a traceback; --partial reads a log cut short."""

from __future__ import annotations

import json
import random
import subprocess
import sys
from pathlib import Path

import pytest
from mcap.writer import Writer

from tests.tools.analyze_fixtures import analyze, sim_run, write_tlog
from tools.cli import main

OTHER_DBC = """VERSION ""
BS_:
BU_: X
BO_ 1234 Other: 8 X
 SG_ speed : 0|16@1+ (0.01,0) [0|655.35] "m/s" X
"""


@pytest.fixture(scope="module")
def good(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    d = tmp_path_factory.mktemp("good")
    run = sim_run(d, seed=6, extra=("--max-time", "8"))
    return {"mcap": run["log"], "can": run["can_log"], "tlog": write_tlog(d / "ok.tlog"),
            "dir": d}


def _cases(good: dict[str, Path], d: Path) -> list[list[str]]:
    """(argv tail) of 40 bad inputs, files written into d."""
    rng = random.Random(7)
    data = good["mcap"].read_bytes()
    cases: list[list[str]] = []

    def put(name: str, content: bytes) -> str:
        (d / name).write_bytes(content)
        return str(d / name)

    for i, cut in enumerate([0, 1, 4, 7, 8, 9, 20, 64, 200, 1000, len(data) // 3,
                             len(data) // 2, len(data) - 100, len(data) - 9, len(data) - 1]):
        cases.append([put(f"cut{i}.mcap", data[:cut])])  # truncated at many offsets
    for i in range(3):
        cases.append([put(f"random{i}.mcap", rng.randbytes(5000))])
    for i in range(2):
        body = bytearray(data)
        for _ in range(50):
            body[rng.randrange(len(body) // 4, len(body) * 3 // 4)] = rng.randrange(256)
        cases.append([put(f"flipped{i}.mcap", bytes(body))])  # corrupt chunks, intact ends
    cases.append([put("magic.mcap", b"\x00" + data[1:])])  # wrong magic
    cases.append([put("magic_only.mcap", data[:8] + rng.randbytes(3000))])
    other = d / "other.mcap"
    with open(other, "wb") as f:  # a valid MCAP from another tool: no dockpilot channels
        w = Writer(f)
        w.start()
        sid = w.register_schema("x", "jsonschema", b"{}")
        cid = w.register_channel("/foo", "json", sid)
        w.add_message(cid, 0, b"{}", 0)
        w.finish()
    cases.append([str(other)])
    tlog = good["tlog"].read_bytes()
    cases.append([put("random0.tlog", rng.randbytes(4000))])
    cases.append([put("random1.tlog", b"\xfe" * 8 + rng.randbytes(4000))])
    cases.append([put("cut.tlog", tlog[: len(tlog) // 2 + 5])])  # mid-packet
    cases.append([put("empty.tlog", b"")])
    cases.append([put("random.log", rng.randbytes(3000))])
    cases.append([put("text.log", b"hello\nnot a candump line\n")])
    cases.append([put("random.blf", rng.randbytes(3000))])
    cases.append([put("random.asc", rng.randbytes(3000))])
    cases.append([put("empty.log", b"")])
    cases.append([put("notes.txt", b"just some notes\n")])  # wrong extension
    cases.append([put("table.csv", b"a,b\n1,2\n")])
    cases.append([str(d / "missing.mcap")])  # missing file
    cases.append([str(d)])  # a directory
    cases.append([str(good["can"]), "--dbc", put("garbage.dbc", rng.randbytes(500))])
    cases.append([str(good["can"]), "--dbc", put("other.dbc", OTHER_DBC.encode())])
    cases.append([str(good["can"]), "--dbc", str(d / "no_such.dbc")])
    cases.append([str(good["mcap"]), put("cut_b.mcap", data[: len(data) // 2])])  # one of two
    return cases


def test_forty_bad_logs_one_line_exit_2(good: dict[str, Path], tmp_path: Path,
                                        capsys: pytest.CaptureFixture[str]) -> None:
    cases = _cases(good, tmp_path)
    assert len(cases) == 40
    capsys.readouterr()
    for argv in cases:
        rc = main(["analyze", *argv, "--json"])  # an exception here fails the test
        out, err = capsys.readouterr()
        assert rc == 2, (argv, out, err)
        lines = err.strip().splitlines()
        assert len(lines) == 1 and lines[0].startswith("dockpilot analyze: error: "), (argv, err)
        assert "Traceback" not in err and out == "", argv
    # and as a user runs it: a separate process, no traceback
    for argv in (cases[5], cases[22], cases[-3]):
        proc = analyze(*argv)
        assert proc.returncode == 2 and "Traceback" not in proc.stderr
        assert len(proc.stderr.strip().splitlines()) == 1


def test_partial_reads_a_log_cut_short(good: dict[str, Path], tmp_path: Path) -> None:
    data = good["mcap"].read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: len(data) * 2 // 3])
    proc = subprocess.run([sys.executable, "-m", "tools.cli", "analyze", str(cut), "--json",
                           "--partial"], capture_output=True, text=True, check=False)
    assert proc.returncode == 0, proc.stderr
    doc = json.loads(proc.stdout)
    full = json.loads(analyze(str(good["mcap"]), "--json").stdout)
    assert "truncated" in doc and 0 < doc["ticks"] < full["ticks"]
