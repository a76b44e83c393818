"""The command line builds the flags of the command it runs alone: ``posture-gym --help``
imports no experiment (nor matplotlib: 0.4 s against 2.0-2.7 s before), and a command
imports its own module, not the others'."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from posture_gym import cli
from posture_gym.cli.commands import COMMANDS, module_of

PROBE = """
import json, sys
from posture_gym.cli import main
try:
    main(sys.argv[1:])
except SystemExit as exc:
    code = exc.code
loaded = sorted(m for m in sys.modules if m.startswith(("posture_gym", "matplotlib")))
print(json.dumps({"code": code, "modules": loaded}))
"""


def _run(*argv: str) -> tuple[dict, str]:
    done = subprocess.run([sys.executable, "-c", PROBE, *argv], capture_output=True, text=True, check=True)
    *printed, last = done.stdout.strip().splitlines()
    return json.loads(last), "\n".join(printed)


def test_the_top_level_help_lists_every_command_and_imports_no_experiment():
    result, printed = _run("--help")
    assert result["code"] == 0
    for name, help_line in COMMANDS.items():
        assert name in printed and help_line.split()[0] in printed
    loaded = result["modules"]
    assert not [m for m in loaded if m.startswith("matplotlib")]
    light = {"posture_gym.experiments", "posture_gym.experiments.folders"}  # the lazy package, the lock
    assert not [m for m in loaded if m.startswith("posture_gym.experiments") and m not in light]
    assert not [m for m in loaded if m in {module_of(c) for c in COMMANDS}]


@pytest.mark.parametrize("command", ["demo", "compile"])
def test_a_commands_help_builds_its_own_flags_and_no_other_commands(command):
    result, printed = _run(command, "--help")
    assert result["code"] == 0 and "--" in printed.split("options:")[-1]
    cli_modules = {m for m in result["modules"] if m in {module_of(c) for c in COMMANDS}}
    assert cli_modules == {module_of(command)}


def test_every_command_has_its_module_and_the_full_parser_takes_each_ones_flags():
    parser = cli.build_parser()
    choices = parser._subparsers._group_actions[0].choices  # argparse's subparser table
    assert list(choices) == list(COMMANDS)
    assert all(len(choices[name]._actions) > 1 for name in COMMANDS)  # more than its --help
    listed = cli.build_parser([])._subparsers._group_actions[0].choices
    assert all(len(listed[name]._actions) == 1 for name in COMMANDS)  # its --help alone


def test_build_parser_takes_a_command_name_and_refuses_unknown_ones():
    demo = cli.build_parser("demo")  # one name, not its letters
    assert demo.parse_args(["demo", "--out", "x"]).out is not None
    with pytest.raises(ValueError, match="no such command: dem "):
        cli.build_parser(["dem"])
