"""``fly --sim --sim-param NAME=VALUE``: the simulated autopilot's parameters set before it
boots (as ``panelsweep sim --param``); a bad item is one line and exit 2 before anything is
planned or flown. That the values reach the flying autopilot is checked on a flight:
tests/companion/test_executor.py's phases test reads the low RTL of helpers.flights.LOW_RTL in
the tlog."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from companion.cli import main
from companion.cli.fly import FlyConfig
from companion.cli.fly.config import parse_sim_params

EXAMPLES = Path(__file__).resolve().parents[2] / "examples"


@pytest.mark.parametrize(("item", "why"), [
    ("RTL_ALT", "expected NAME=VALUE"), ("=300", "expected NAME=VALUE"),
    ("RTL_ALTT=300", "has no parameter RTL_ALTT"), ("RTL_ALT=x", "'x' is not a finite number"),
    ("RTL_ALT=inf", "'inf' is not a finite number"), ("RTL_ALT=nan", "not a finite number"),
    ("RTL_RETURN_ALT=3", "arducopter has no parameter RTL_RETURN_ALT"),
])
def test_bad_sim_param_is_refused_before_the_flight(tmp_path, capsys, monkeypatch, item, why):
    monkeypatch.chdir(tmp_path)
    code = main(["fly", "--sim", str(EXAMPLES / "rooftop-3.yaml"), "--quiet",
                 "--sim-param", "RTL_LOIT_TIME=0", "--sim-param", item])
    out, err = capsys.readouterr()
    assert code == 2, err
    (line,) = err.strip().splitlines()
    assert "--sim-param" in line and repr(item) in line and why in line, line
    assert "Traceback" not in err + out
    assert os.listdir(tmp_path) == []


def test_sim_param_without_sim_is_refused(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    code = main(["fly", str(EXAMPLES / "rooftop-3.yaml"), "--connect", "udpin://127.0.0.1:0",
                 "--sim-param", "RTL_ALT=300"])
    err = capsys.readouterr().err
    assert code == 2 and "--sim" in err and len(err.strip().splitlines()) == 1
    assert os.listdir(tmp_path) == []


def test_sim_params_are_the_flavours_names_in_its_units():
    cfg = FlyConfig(mission="m.yaml", sim=True, sim_params=("rtl_alt=300", "RTL_LOIT_TIME=0"))
    assert parse_sim_params(cfg) == {"RTL_ALT": 300.0, "RTL_LOIT_TIME": 0.0}
    px4 = FlyConfig(mission="m.yaml", sim=True, flavor="px4", sim_params=("RTL_RETURN_ALT=3",))
    assert parse_sim_params(px4) == {"RTL_RETURN_ALT": 3.0}
    assert parse_sim_params(FlyConfig(mission="m.yaml", sim=True)) == {}
