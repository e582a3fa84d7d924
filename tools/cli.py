"""The `dockpilot` command: one sub-command per module in tools/, wired here."""

from __future__ import annotations

import argparse
import importlib
import sys

# (sub-command, module in tools/, one-line help). Each module defines
# `configure(parser)` to add its arguments and `run(args) -> int` (the exit code).
COMMANDS: tuple[tuple[str, str, str], ...] = (
    ("sim", "tools.sim_cmd", "lockstep SIL docking run (the main job): summary, log, plot"),
    ("run", "tools.run_cmd", "run the controller against a vehicle reached through a link"),
    ("sweep", "tools.sweep_cmd", "Monte Carlo of lockstep docking runs"),
    ("emulate", "tools.emulate_cmd", "run the SIL vehicle emulator as its own real-time process"),
    ("track", "tools.track_cmd", "pure-pursuit path-tracking evaluation on a course"),
    ("can-load", "tools.can_load_cmd", "bus load of the DBC frame schedule"),
    ("analyze", "tools.analyze_cmd", "analyse run logs (MCAP, .tlog, CAN): metrics, plots, report"),
)


def build_parser() -> argparse.ArgumentParser:
    """Build the top-level parser with every available sub-command."""
    parser = argparse.ArgumentParser(
        prog="dockpilot",
        description="Real-time docking controller for ground vehicles (CAN, SIL emulator).",
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name, module_name, help_text in COMMANDS:
        module = importlib.import_module(module_name)
        p = sub.add_parser(name, help=help_text, description=help_text)
        module.configure(p)
        p.set_defaults(_run=module.run)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Entry point of the `dockpilot` console script; returns the process exit code."""
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "_run", None):
        parser.print_help()
        return 2
    return int(args._run(args) or 0)


if __name__ == "__main__":
    sys.exit(main())
