"""`sitl` — the ground-side command.

Each subcommand lives in its own module exposing ``register(subparsers)``, which adds an
argparse parser whose ``func(args) -> int`` runs it. Configuration errors print one line
naming the field and exit with status 2; a plant or autopilot process that fails prints one line naming
the process and its error (and where its log is) and exits with status 1.
"""

from __future__ import annotations

import argparse
import importlib
import os
import sys

from gcs_tools.launch import FlightError
from sitl_common.config import ConfigError

#: Modules that contribute subcommands, in help order.
COMMAND_MODULES = (
    "gcs_tools.fly",
    "gcs_tools.report",
    "gcs_tools.wind_cmd",
    "gcs_tools.latency",
    "gcs_tools.monitor",
    "gcs_tools.record",
    "gcs_tools.mission_cmd",
    "gcs_tools.vehicle_cmd",
    "gcs_tools.up",
)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="sitl", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True
    for name in COMMAND_MODULES:
        importlib.import_module(name).register(sub)
    return parser


def dispatch(parser: argparse.ArgumentParser, argv: list[str] | None = None) -> int:
    """Parse and run; a ConfigError becomes one line naming the field and exit status 2."""
    args = parser.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except ConfigError as exc:
        print(f"{parser.prog}: error: {exc}", file=sys.stderr)
        return 2
    except FlightError as exc:
        print(f"{parser.prog}: error: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        return 130
    except BrokenPipeError:  # `sitl ... | head`: the reader left; no traceback
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0


def main(argv: list[str] | None = None) -> int:
    return dispatch(build_parser(), argv)


def main_for(register, argv: list[str] | None = None) -> int:
    """One command module on its own (``python -m gcs_tools.<module> COMMAND ...``): only its subcommands."""
    parser = argparse.ArgumentParser(prog="sitl")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True
    register(sub)
    return dispatch(parser, argv)


if __name__ == "__main__":
    sys.exit(main())
