"""The lag-hw CLI: --help everywhere, info, and one-line errors (never a traceback)."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from lag_hw.cli.main import build_parser


def lag_hw_cli(*args: str, check: bool = False) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "lag_hw.cli.main", *args], capture_output=True, text=True,
                          check=check, timeout=300)


def _commands(parser, prefix=()):
    for action in parser._actions:
        if action.__class__.__name__ == "_SubParsersAction":
            for name, sub in action.choices.items():
                yield (*prefix, name)
                yield from _commands(sub, (*prefix, name))


COMMANDS = list(_commands(build_parser()))


def test_there_are_commands():
    assert ("info",) in COMMANDS and ("bench", "sim") in COMMANDS


@pytest.mark.parametrize("cmd", COMMANDS, ids=" ".join)
def test_every_command_has_help(cmd):
    r = lag_hw_cli(*cmd, "--help")
    assert r.returncode == 0, r.stderr
    assert "usage: lag-hw" in r.stdout


def test_top_level_help():
    r = lag_hw_cli("--help")
    assert r.returncode == 0 and "info" in r.stdout


def test_info_json_lists_drivers():
    r = lag_hw_cli("info", "--json", "--no-render-check", check=True)
    info = json.loads(r.stdout)
    assert "mujoco" in info["drivers"]["arm"] and "ati_netcan" in info["drivers"]["ft"]


def test_unknown_command_is_one_line_exit_2():
    r = lag_hw_cli("fly")
    assert r.returncode == 2
    assert "Traceback" not in r.stderr and len(r.stderr.strip().splitlines()) == 1
