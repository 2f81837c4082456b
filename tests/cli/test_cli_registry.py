import subprocess
import sys
from pathlib import Path

import pytest

from companion.cli import COMMAND_MODULES, build_parser, main

ROOT = Path(__file__).resolve().parents[2]


def test_every_command_group_is_registered():
    parser = build_parser()
    sub = next(a for a in parser._actions if a.dest == "command")
    assert set(sub.choices) >= set(COMMAND_MODULES)


def test_a_missing_command_module_is_an_error_not_a_silently_missing_command(monkeypatch):
    import companion.cli as cli

    monkeypatch.setattr(cli, "COMMAND_MODULES", (*COMMAND_MODULES, "no_such_group"))
    with pytest.raises(ModuleNotFoundError, match=r"companion\.cli\.no_such_group"):
        cli.build_parser()


def test_bad_arguments_exit_2_one_line():
    r = subprocess.run([sys.executable, "-m", "companion", "no-such-command"],
                       capture_output=True, text=True)
    assert r.returncode == 2
    assert len(r.stderr.strip().splitlines()) == 1
    assert "Traceback" not in r.stderr


# Bad arguments of every command group end as one stderr line and exit 2 (issue 2 "CLI"), never
# a traceback: argparse errors, bad values, missing/unreadable input files, unwritable outputs.
# All are refused before any work starts, so the in-process runs are quick.
_M = "examples/rooftop-3.yaml"
_NODIR = "/nonexistent-dir/out"
BAD = [
    (["arm", "pose", "1", "2", "--airframe", "/etc/hostname"], "not valid TOML"),
    (["arm", "ik", "nan", "3"], "X_CM must be finite"),
    (["arm", "ik", "3", "4", "--psi-deg", "x"], "must be a number"),
    (["workspace", "--x-m-mm", "inf"], "--x-m-mm"),
    (["workspace", "--grid", "30", "--plot", _NODIR + ".png"], "cannot write"),
    (["plan"], "required"),
    (["plan", "nope.yaml"], "nope.yaml"),
    (["plan", "/etc/hostname"], "a mission file is a mapping"),
    (["plan", _M, "--firmware", "apm"], "invalid choice"),
    (["plan", _M, "--plot", "p.jpg"], "must end in .png"),
    (["plan", _M, "--json", _NODIR + ".json"], "cannot write"),
    (["plan", _M, "--qgc", _NODIR + ".plan"], "cannot write"),
    (["rig"], "give a scenario"),
    (["rig", "--scenario", "V"], "invalid choice"),
    (["rig", "--scenario", "I", "--omega", "-1"], "--omega"),
    (["rig", "--scenario", "I", "--joint-speed", "0"], "--joint-speed"),
    (["rig", "--scenario", "I", "--noise-deg", "nan"], "--noise-deg"),
    (["rig", "--scenario", "I", "--coupling-inertia", "-1"], "--coupling-inertia"),
    (["rig", "--scenario", "I", "--airframe", "nope"], "not a preset name"),
    (["rig", "--scenario", "I", "--plot", "r.jpg"], "must end in .png"),
    (["sim", "--listen", "bogus"], "expected KIND:HOST:PORT"),
    (["sim", "--speedup", "0"], "--speedup"),
    (["sim", "--world", "nope.yaml"], "nope.yaml"),
    (["sim", "--airframe", "nope"], "not a preset name"),
    (["sim", "--param", "X"], "NAME=VALUE"),
    (["sim", "--duration", "-1"], "--duration"),
    (["sim", "--sysid", "0"], "--sysid"),
    (["fly", "--sim"], "required"),
    (["fly", "nope.yaml", "--sim"], "nope.yaml"),
    (["fly", _M, "--sim", "--fault", "zz"], "--fault"),
    (["fly", _M, "--sim", "--law", "pid"], "invalid choice"),
    (["fly", _M, "--sim", "--rate", "0"], "--rate"),
    (["fly", _M, "--sim", "--gps-error-m", "-1"], "--gps-error-m"),
    (["fly", _M, "--sim", "--sorties", "0"], "--sorties"),
    (["fly", _M, "--sim", "--takeoff-alt", "nan"], "--takeoff-alt"),
    (["report"], "required"),
    (["report", "/nonexistent-dir"], "not a flight directory"),
    (["hw"], "required"),
    (["hw", "check", "--hardware", "x"], "invalid choice"),
    (["hw", "check", "--hardware", "sim", "--airframe", "nope"], "not a preset name"),
    (["hw", "check", "--hardware", "sim", "--plot", _NODIR + ".png"], "cannot write"),
    (["hw", "pins", "--config", "nope.toml"], "not a preset name"),
    (["hw", "pins", "--config", "/etc/hostname"], "not valid TOML"),
]


@pytest.mark.parametrize("argv,needle", BAD, ids=lambda v: " ".join(v) if isinstance(v, list)
                         else None)
def test_every_command_refuses_bad_arguments_in_one_line(argv, needle, capsys, monkeypatch):
    monkeypatch.chdir(ROOT)
    try:
        rc = main(argv)
    except SystemExit as exc:
        rc = exc.code
    err = capsys.readouterr().err
    assert rc == 2, err
    assert len(err.strip().splitlines()) == 1 and needle in err, err
    assert "Traceback" not in err


def test_bad_argument_table_covers_every_command_group():
    argvs = [getattr(b, "values", b)[0] for b in BAD]
    assert {a[0] for a in argvs} >= set(COMMAND_MODULES)
