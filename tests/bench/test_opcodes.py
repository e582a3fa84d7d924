"""bench.opcodes: opcodes per lockstep tick, attributed to the modules that execute them."""

from __future__ import annotations

import json

from bench import opcodes


def test_a_short_run_counts_every_layer_of_the_tick() -> None:
    ticks, counts = opcodes.count_opcodes("diffdrive", 0.2)
    assert ticks == 21  # 100 Hz, deadlines 0 .. 0.2 s
    for module in ("controller/step.py", "controller/ekf.py", "bridge/can_link.py",
                   "firmware_sim/vehicle.py"):
        assert counts[module] > 0, module
    assert "bench/opcodes.py" not in counts  # the tracer itself does not count


def test_the_same_run_executes_the_same_opcodes() -> None:
    assert opcodes.count_opcodes("ackermann", 0.1) == opcodes.count_opcodes("ackermann", 0.1)


def test_json_output_and_bad_seconds(capsys) -> None:  # type: ignore[no-untyped-def]
    assert opcodes.main(["--seconds", "0.1", "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["ticks"] == 11 and doc["total"] == sum(doc["modules"].values()) > 0
    assert opcodes.main(["--seconds", "0"]) == 2
    assert "--seconds 0.0: expected > 0" in capsys.readouterr().err
