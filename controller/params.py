"""Parameters declared once: each dataclass field carries its range, unit and doc in metadata.

The same idiom as firmware_sim/scenario.py (which keeps its own copy: the plant package may not
import controller/): a field is declared with `number(...)`, `integer(...)`, `choice(...)` or
`flag(...)`, and `validate(obj)` in `__post_init__` checks every declared field, raising
`ParamError` naming the key, the value and the allowed range. `describe(cls)` lists the rows
(name, default, allowed, unit, doc) for `--print-schema` style help.

    @dataclass(frozen=True, slots=True)
    class PIParams:
        kp: float = number(1.0, 0.0, 100.0, "-", "proportional gain")

        def __post_init__(self) -> None:
            validate(self)
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any


class ParamError(ValueError):
    """A parameter has the wrong type or is outside its declared range."""


def number(default: float, lo: float, hi: float, unit: str, doc: str) -> Any:
    """A finite float parameter in the inclusive range [lo, hi]."""
    meta = {"kind": "number", "range": (lo, hi), "unit": unit, "doc": doc}
    return dataclasses.field(default=default, metadata=meta)


def integer(default: int, lo: int, hi: int, doc: str) -> Any:
    """An integer parameter in the inclusive range [lo, hi]."""
    meta = {"kind": "integer", "range": (lo, hi), "unit": "-", "doc": doc}
    return dataclasses.field(default=default, metadata=meta)


def choice(default: Any, choices: tuple[Any, ...], doc: str) -> Any:
    """A parameter restricted to one of `choices` (strings or numbers)."""
    meta = {"kind": "choice", "choices": choices, "unit": "-", "doc": doc}
    return dataclasses.field(default=default, metadata=meta)


def flag(default: bool, doc: str) -> Any:
    """A boolean parameter."""
    return dataclasses.field(default=default, metadata={"kind": "flag", "unit": "-", "doc": doc})


def _allowed(meta: dict[str, Any]) -> str:
    """Human text of what a field allows (built only for errors and help)."""
    kind = meta["kind"]
    if kind in ("number", "integer"):
        lo, hi = meta["range"]
        what = "a number" if kind == "number" else "an integer"
        return f"{what} in [{lo:g}, {hi:g}]"
    if kind == "choice":
        return "one of " + ", ".join(repr(c) for c in meta["choices"])
    return "True or False"


def _ok(meta: dict[str, Any], value: Any) -> bool:
    """Whether value fits the field's declaration."""
    kind = meta["kind"]
    if kind == "flag":
        return isinstance(value, bool)
    if kind == "choice":
        return value in meta["choices"]
    if isinstance(value, bool):
        return False
    lo, hi = meta["range"]
    if kind == "integer":
        return isinstance(value, int) and lo <= value <= hi
    return isinstance(value, int | float) and math.isfinite(value) and lo <= value <= hi


def validate(obj: Any, prefix: str = "") -> None:
    """Check every declared field of dataclass instance obj; ParamError names key, value, range."""
    for f in dataclasses.fields(obj):
        meta = f.metadata
        if "kind" not in meta:
            continue
        value = getattr(obj, f.name)
        if not _ok(dict(meta), value):
            key = f"{prefix}{f.name}"
            raise ParamError(f"{key}={value!r}: expected {_allowed(dict(meta))}")


def describe(cls: type) -> list[tuple[str, Any, str, str, str]]:
    """Rows (name, default, allowed, unit, doc) of every declared field of dataclass cls."""
    rows = []
    for f in dataclasses.fields(cls):
        meta = f.metadata
        if "kind" in meta:
            rows.append((f.name, f.default, _allowed(dict(meta)), meta["unit"], meta["doc"]))
    return rows
