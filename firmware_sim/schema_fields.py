"""The scenario schema's field helpers: each field carries its kind, range or choices and doc.

A scenario section is a frozen dataclass whose fields are declared with these helpers; the
loader (firmware_sim.scenario) validates TOML values against the metadata and
`schema_table()` lists it. The same idiom as controller/params.py, kept separately because
the plant package may not import controller/.
"""

from __future__ import annotations

from dataclasses import field
from typing import Any


class ScenarioError(ValueError):
    """A scenario key is unknown, has the wrong type, or its value is out of range."""


def _num(default: float, lo: float, hi: float, doc: str) -> Any:
    """A float parameter with an inclusive allowed range [lo, hi]."""
    return field(default=default, metadata={"kind": float, "range": (lo, hi), "doc": doc})


def _int(default: int, lo: int, hi: int, doc: str) -> Any:
    """An integer parameter with an inclusive allowed range [lo, hi]."""
    return field(default=default, metadata={"kind": int, "range": (lo, hi), "doc": doc})


def _choice(default: str, choices: tuple[str, ...], doc: str) -> Any:
    """A string parameter restricted to `choices`."""
    return field(default=default, metadata={"kind": str, "choices": choices, "doc": doc})


def _events(parser: str, syntax: str, doc: str) -> Any:
    """A tuple of fault events given as strings ("SYNTAX") or a list of them."""
    return field(
        default=(), metadata={"kind": "events", "parser": parser, "syntax": syntax, "doc": doc}
    )


def _section(cls: type, doc: str) -> Any:
    """A nested table."""
    return field(default_factory=cls, metadata={"kind": "section", "doc": doc})
