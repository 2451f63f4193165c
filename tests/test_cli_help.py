"""`sitl --help` and every `sitl COMMAND --help` describe the command and every option; `sitl --version`."""

import argparse
import subprocess
import sys

import pytest

from gcs_tools.cli import COMMANDS, build_parser, version


def _subparsers(parser: argparse.ArgumentParser) -> dict[str, argparse.ArgumentParser]:
    action = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    return dict(action.choices)


def _commands():
    """(name, parser) of every command and nested action (`mission upload` ...)."""
    out = []
    for name, parser in _subparsers(build_parser()).items():
        out.append((name, parser))
        if any(isinstance(a, argparse._SubParsersAction) for a in parser._actions):
            out += [(f"{name} {sub}", p) for sub, p in _subparsers(parser).items()]
    return out


def test_the_command_table_names_every_subcommand():
    assert set(_subparsers(build_parser())) == set(COMMANDS)


@pytest.mark.parametrize("name, parser", _commands(), ids=lambda v: v if isinstance(v, str) else "")
def test_every_command_has_a_description_and_every_option_a_help_line(name, parser):
    assert parser.description and len(parser.description) > 20, name
    for action in parser._actions:
        if isinstance(action, (argparse._HelpAction, argparse._SubParsersAction)):
            continue
        assert action.help, f"sitl {name}: {action.option_strings or action.dest} has no help"


def test_each_vehicle_command_says_what_it_does():
    descriptions = {n: p.description for n, p in _subparsers(build_parser()).items()
                    if n in ("arm", "disarm", "takeoff", "land", "rtl", "mode")}
    assert len(set(descriptions.values())) == 6
    assert "MAV_CMD_NAV_TAKEOFF" in descriptions["takeoff"] and "MAV_CMD_NAV_LAND" in descriptions["land"]


def test_version():
    out = subprocess.run([sys.executable, "-m", "gcs_tools.cli", "--version"], capture_output=True, text=True,
                         timeout=60)
    assert out.returncode == 0 and out.stdout.strip() == f"sitl (fxt-sitl) {version()}" and version() != "unknown"
