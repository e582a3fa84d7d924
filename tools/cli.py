"""The `dockpilot` command: one sub-command per module in tools/, wired here."""

from __future__ import annotations

import argparse
import importlib
import sys

from tools.usage import EXIT_USAGE, OneLineParser, UsageError, one_line

# (sub-command, module in tools/, one-line help). Each module defines
# `configure(parser)` to add its arguments and `run(args) -> int` (the exit code).
COMMANDS: tuple[tuple[str, str, str], ...] = (
    ("sim", "tools.sim_cmd", "lockstep SIL docking run (the main job): summary, log, plot"),
    ("run", "tools.run_cmd", "run the controller against a vehicle reached through a link"),
    ("sweep", "tools.sweep_cmd", "Monte Carlo of lockstep docking runs"),
    ("emulate", "tools.emulate_cmd", "run the SIL vehicle emulator as its own real-time process"),
    ("track", "tools.track_cmd", "pure-pursuit path-tracking evaluation on a course"),
    ("can-load", "tools.can_load_cmd", "bus load of the DBC frame schedule"),
    ("faults", "tools.faults_cmd", "closed-loop fault campaign: one pass/fail row per fault"),
    ("soak", "tools.soak_cmd", "dock/undock cycles for a simulated hour with random faults"),
    ("analyze", "tools.analyze_cmd", "analyse run logs (MCAP, .tlog, CAN): metrics, plots, report"),
)


def build_parser() -> argparse.ArgumentParser:
    """Build the top-level parser with every available sub-command."""
    parser = OneLineParser(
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


def _usage_errors() -> tuple[type[BaseException], ...]:
    """Exception types that mean bad user input (printed as one line, exit code 2)."""
    from firmware_sim.scenario import ScenarioError
    from tools.controller_config import ConfigError
    from tools.executor import ExecutorError

    return (UsageError, ScenarioError, ConfigError, ExecutorError)


def main(argv: list[str] | None = None) -> int:
    """Entry point of the `dockpilot` console script; returns the process exit code.

    Bad user input (UsageError, ScenarioError, ConfigError, ExecutorError, argparse errors)
    ends as one line on stderr and exit code 2, never a traceback.
    """
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "_run", None):
        parser.error(f"a COMMAND is required, one of {', '.join(n for n, _, _ in COMMANDS)}")
    try:
        return int(args._run(args) or 0)
    except _usage_errors() as exc:
        sys.stderr.write(f"dockpilot {args.command}: error: {one_line(exc)}\n")
        return EXIT_USAGE


if __name__ == "__main__":
    sys.exit(main())
