"""Live view: the run log's channels served on Foxglove's WebSocket protocol (Foxglove SDK).

`--foxglove [PORT]` on `dockpilot run` and `dockpilot sim --realtime` starts the SDK's server
on 127.0.0.1:PORT (default 8765; 0 picks a free port) inside the log writer: the loop thread
only enqueues records (never blocks), the writer thread logs each message once and the SDK
sends it to the file and to every subscribed viewer (a slow viewer loses messages, the loop
never waits). Open Foxglove, "Open connection", ws://127.0.0.1:PORT.
"""

from __future__ import annotations

import argparse
import sys

DEFAULT_PORT = 8765


def port_number(text: str) -> int:
    """argparse type: a TCP port 0..65535 (0 = any free port)."""
    try:
        port = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r}: expected a TCP port number 0..65535"
                                         ) from None
    if not 0 <= port <= 65535:
        raise argparse.ArgumentTypeError(f"{port}: expected a TCP port number 0..65535")
    return port


def add_foxglove_argument(p: argparse.ArgumentParser) -> None:
    """Add `--foxglove [PORT]` to a sub-command's parser."""
    p.add_argument("--foxglove", nargs="?", const=DEFAULT_PORT, default=None, type=port_number,
                   metavar="PORT", help="serve the run live to Foxglove on ws://127.0.0.1:PORT "
                                        f"(default {DEFAULT_PORT}; 0 = a free port)")


def announce(port: int | None) -> None:
    """Tell the user (stderr) where the live view is served."""
    if port is not None:
        print(f"foxglove live view on ws://127.0.0.1:{port}", file=sys.stderr, flush=True)
