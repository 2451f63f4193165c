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

#: Which module registers each subcommand, in help order: `sitl fly ...` imports only gcs_tools.fly (0.2 s less
#: start-up).
COMMANDS = {"fly": "gcs_tools.fly", "report": "gcs_tools.report", "wind": "gcs_tools.wind_cmd",
            "latency": "gcs_tools.latency", "monitor": "gcs_tools.monitor", "router": "gcs_tools.monitor",
            "record": "gcs_tools.record", "plot": "gcs_tools.record", "mission": "gcs_tools.mission_cmd",
            **{c: "gcs_tools.vehicle_cmd" for c in ("arm", "disarm", "takeoff", "land", "rtl", "mode")},
            "up": "gcs_tools.up", "compose": "gcs_tools.compose_cmd", "sweep": "gcs_tools.sweep", "tune": "gcs_tools.tune", "health": "gcs_tools.health"}
#: The modules that contribute subcommands, in help order.
COMMAND_MODULES = tuple(dict.fromkeys(COMMANDS.values()))


def version() -> str:
    from importlib.metadata import PackageNotFoundError
    from importlib.metadata import version as package_version

    try:
        return package_version("fxt-sitl")
    except PackageNotFoundError:  # pragma: no cover - run from a source tree that was never installed
        return "unknown"


def build_parser(argv: list[str] | None = None) -> argparse.ArgumentParser:
    """The `sitl` parser; given ``argv`` naming a subcommand, only that subcommand's module is imported."""
    parser = argparse.ArgumentParser(
        prog="sitl", description="The ground side of fxt-sitl: fly the paper's scenario and report on it, inspect "
                                 "the wind, measure the loop's latency, run plant + autopilot for ground stations, "
                                 "and monitor, record and fly a running vehicle.",
        epilog="`sitl COMMAND --help` describes each command and its options.")
    parser.add_argument("--version", action="version", version=f"sitl (fxt-sitl) {version()}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True
    first = next((a for a in (argv or []) if not a.startswith("-")), None)
    modules = [COMMANDS[first]] if first in COMMANDS else COMMAND_MODULES
    for name in modules:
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
    argv = sys.argv[1:] if argv is None else list(argv)
    return dispatch(build_parser(argv), argv)


def main_for(register, argv: list[str] | None = None) -> int:
    """One command module on its own (``python -m gcs_tools.<module> COMMAND ...``): only its subcommands."""
    parser = argparse.ArgumentParser(prog="sitl")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True
    register(sub)
    return dispatch(parser, argv)


if __name__ == "__main__":
    sys.exit(main())
