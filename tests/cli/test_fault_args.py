"""``--fault T:KIND[:ARG...]`` is checked before the flight (issue 13): a bad one is one line on
stderr and exit 2, nothing planned, connected or written; a good one reaches the injector."""

from __future__ import annotations

import inspect
import os
from pathlib import Path

import pytest

from companion.cli import main
from sim_bridge.faults import FAULT_ARGS, FAULT_KINDS, FaultInjector, parse_fault_spec

EXAMPLES = Path(__file__).resolve().parents[2] / "examples"

BAD = ["3:link_loss", "3:link_loss:abc", "3:link_loss:-1", "3:link_loss:inf", "3:link_loss:0",
       "x:slider_jam", "-1:slider_jam", "nan:slider_jam", "inf:slider_jam", "3:nope", "3",
       "3:", "", "3:low_battery:2", "3:low_battery:nan", "3:gps_glitch:1",
       "3:gps_glitch:1:0", "3:wind_gust:1,2:5", "3:wind_gust:1,2,x:5", "3:servo_stall:3",
       "3:servo_stall", "3:limit_switch_stuck:middle", "3:slider_jam:maybe",
       "3:slider_jam:1:2", "3:pilot_mode_change:", "3:pilot_mode_change:LO ITER", "3:_log",
       "3:__init__", "3:subscribe", "3:link_down"]

GOOD = ["120:slider_jam", "90:pilot_mode_change:LOITER", "60:low_battery",
        "60:low_battery:0.1", "5:gps_glitch:2:10", "5:gps_glitch:1,0,0:10",
        "5:wind_gust:3,0,0:4", "5:servo_stall:q2", "5:limit_switch_stuck:end:false",
        "5:encoder_dropout", "0:link_loss:3", "5:slider_jam:off"]


@pytest.mark.parametrize("spec", BAD)
def test_bad_fault_is_refused_before_the_flight(tmp_path, capsys, monkeypatch, spec):
    monkeypatch.chdir(tmp_path)
    code = main(["fly", "--sim", str(EXAMPLES / "rooftop-3.yaml"), "--quiet", f"--fault={spec}"])
    out, err = capsys.readouterr()
    assert code == 2, err
    (line,) = err.strip().splitlines()
    assert line.startswith("panelsweep: error: --fault ") and repr(spec) in line, line
    assert "Traceback" not in err + out
    assert os.listdir(tmp_path) == []            # no flight directory, nothing flown


def test_fault_without_sim_is_refused(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    code = main(["fly", str(EXAMPLES / "rooftop-3.yaml"), "--connect", "udpin://127.0.0.1:0",
                 "--fault", "3:slider_jam"])
    err = capsys.readouterr().err
    assert code == 2 and "--sim" in err and len(err.strip().splitlines()) == 1
    assert os.listdir(tmp_path) == []


@pytest.mark.parametrize("spec", GOOD)
def test_good_fault_reaches_the_simulated_world(spec):
    from mission.loader import load_mission
    from sim_bridge.world import World

    f = parse_fault_spec(spec)
    assert f.t == float(spec.split(":")[0]) and f.kind in FAULT_KINDS
    world = World.from_mission(load_mission(EXAMPLES / "rooftop-3.yaml"))
    ev = f.inject(world.faults)
    assert ev.kind == f.kind
    assert world.faults.counts().get(f.kind, 0) == (0 if ev.cleared else 1)


def test_fault_args_match_the_injector_methods():
    assert set(FAULT_ARGS) == set(FAULT_KINDS)
    for kind, args in FAULT_ARGS.items():
        params = list(inspect.signature(getattr(FaultInjector, kind)).parameters.values())[1:]
        assert [p.name for p in params] == [a[0] for a in args], kind
        assert [p.default is inspect.Parameter.empty for p in params] == [a[2] for a in args]
