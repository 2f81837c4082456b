import subprocess
import sys

from companion.cli import COMMAND_MODULES, build_parser


def test_every_command_group_is_registered():
    parser = build_parser()
    sub = next(a for a in parser._actions if a.dest == "command")
    assert set(sub.choices) >= set(COMMAND_MODULES)


def test_bad_arguments_exit_2_one_line():
    r = subprocess.run([sys.executable, "-m", "companion", "no-such-command"],
                       capture_output=True, text=True)
    assert r.returncode == 2
    assert len(r.stderr.strip().splitlines()) == 1
    assert "Traceback" not in r.stderr
