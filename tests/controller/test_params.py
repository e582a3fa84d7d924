"""controller.params: declared fields are validated with errors naming key, value and range."""

from __future__ import annotations

import math
from dataclasses import dataclass

import pytest

from controller.params import ParamError, choice, describe, flag, integer, number, validate


@dataclass(frozen=True, slots=True)
class _Example:
    gain: float = number(1.0, 0.0, 10.0, "1/s", "a gain")
    count: int = integer(3, 1, 9, "a count")
    mode: str = choice("a", ("a", "b"), "a mode")
    on: bool = flag(True, "a switch")

    def __post_init__(self) -> None:
        validate(self, "example.")


def test_defaults_are_valid_and_described() -> None:
    """The defaults pass; describe() lists every declared field with its range and unit."""
    _Example()
    rows = describe(_Example)
    assert [r[0] for r in rows] == ["gain", "count", "mode", "on"]
    assert rows[0] == ("gain", 1.0, "a number in [0, 10]", "1/s", "a gain")


@pytest.mark.parametrize(("kwargs", "message"), [
    ({"gain": 11.0}, "example.gain=11.0: expected a number in [0, 10]"),
    ({"gain": math.nan}, "example.gain=nan: expected a number in [0, 10]"),
    ({"gain": True}, "example.gain=True: expected a number in [0, 10]"),
    ({"count": 2.0}, "example.count=2.0: expected an integer in [1, 9]"),
    ({"count": 0}, "example.count=0: expected an integer in [1, 9]"),
    ({"mode": "c"}, "example.mode='c': expected one of 'a', 'b'"),
    ({"on": 1}, "example.on=1: expected True or False"),
])
def test_bad_values_are_refused_by_name(kwargs: dict, message: str) -> None:
    """Each bad value raises ParamError whose text names the key, the value and the range."""
    with pytest.raises(ParamError) as info:
        _Example(**kwargs)
    assert str(info.value) == message
