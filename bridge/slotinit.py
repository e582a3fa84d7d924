"""Fast constructors for the frozen, slotted seam dataclasses (controller.types) on the hot path.

The generated __init__ of a frozen dataclass sets every field through object.__setattr__,
about 0.3 us a field; the link builds a Measurements (8 fields), a LinkHealth (6) and one
sample (4-5) per frame every tick. `slot_constructor(cls, n)` returns f(*first n field
values) that makes the same object by writing the slot descriptors directly (the remaining
fields get their defaults), several times cheaper; tests/bridge/test_slotinit.py checks the
result equals cls(...) for every seam type. A class it cannot build that way (not a slotted
dataclass, or one with __post_init__) gets cls itself back. No controller import.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from typing import Any


def slot_constructor(cls: type, n: int | None = None) -> Callable[..., Any]:
    """f(v0, ..., v(n-1)) == cls(v0, ..., v(n-1)) for a frozen slotted dataclass (n: all)."""
    if not dataclasses.is_dataclass(cls) or "__slots__" not in cls.__dict__ \
            or hasattr(cls, "__post_init__"):
        return cls
    fields = dataclasses.fields(cls)
    if n is None:
        n = len(fields)
    if not 0 <= n <= len(fields):
        raise ValueError(f"n = {n!r}: expected 0..{len(fields)} (the fields of {cls.__name__})")
    ns: dict[str, Any] = {"new": object.__new__, "cls": cls}
    body = ["    o = new(cls)"]
    for i, f in enumerate(fields):
        ns[f"s{i}"] = cls.__dict__[f.name].__set__
        if i < n:
            value = f"a{i}"
        elif f.default is not dataclasses.MISSING:
            ns[f"d{i}"] = f.default
            value = f"d{i}"
        elif f.default_factory is not dataclasses.MISSING:
            ns[f"f{i}"] = f.default_factory
            value = f"f{i}()"
        else:
            raise ValueError(f"{cls.__name__}.{f.name}: no default; expected n >= {i + 1}")
        body.append(f"    s{i}(o, {value})")
    body.append("    return o")
    src = f"def make({', '.join(f'a{i}' for i in range(n))}):\n" + "\n".join(body) + "\n"
    exec(compile(src, f"<slot_constructor {cls.__name__}>", "exec"), ns)  # noqa: S102
    make = ns["make"]
    make.__doc__ = f"{cls.__name__}(*first {n} fields), built by its slots."
    return make
