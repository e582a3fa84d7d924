"""User-input errors of the `dockpilot` commands: one line on stderr, exit code 2.

A command raises `UsageError` (or lets a ScenarioError / ConfigError / ExecutorError through);
`tools.cli.main` prints it as `dockpilot COMMAND: error: MESSAGE` on one line and returns 2.
"""

from __future__ import annotations

import argparse
import math
import sys
from typing import NoReturn

EXIT_USAGE = 2
"""Exit code of every user-input error (argparse's own)."""


class UsageError(ValueError):
    """Bad user input (an option, a file, a value): reported on one line, exit code 2."""


def one_line(text: object) -> str:
    """The message collapsed onto one line (newlines and runs of blanks become one space)."""
    return " ".join(str(text).split())


class OneLineParser(argparse.ArgumentParser):
    """ArgumentParser whose errors are one line on stderr (usage hint inline), exit code 2."""

    def error(self, message: str) -> NoReturn:
        """Print `PROG: error: MESSAGE (see PROG --help)` on one line and exit 2."""
        sys.stderr.write(f"{self.prog}: error: {one_line(message)} (see {self.prog} --help)\n")
        raise SystemExit(EXIT_USAGE)


def positive_int(option: str, value: int, minimum: int = 1) -> int:
    """`value` if it is an integer >= minimum, else UsageError naming the option."""
    if isinstance(value, bool) or not isinstance(value, int) or value < minimum:
        raise UsageError(f"{option}={value!r}: expected an integer >= {minimum}")
    return value


def finite_float(option: str, value: float | None, lo: float, hi: float,
                 allow_none: bool = True) -> float | None:
    """`value` if it is a finite number in [lo, hi] (or None when allowed), else UsageError."""
    if value is None and allow_none:
        return None
    if value is None or not (math.isfinite(value) and lo <= value <= hi):
        raise UsageError(f"{option}={value!r}: expected a finite number in [{lo:g}, {hi:g}]")
    return value
