"""``fly --sim --machine-error NAME`` (issue 11): a bad spec is one line and exit 2 before
anything is planned or flown; a good one reaches the simulated world while the companion keeps
the nominal airframe."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from companion.cli import main
from companion.cli.fly import FlyConfig
from companion.cli.fly.config import parse_machine_error
from mission.loader import load_mission

EXAMPLES = Path(__file__).resolve().parents[2] / "examples"


@pytest.mark.parametrize("spec", ["brush+61g", "brush.nope=1", "slider.m_c_kg=x",
                                  "slider.m_c_kg=inf", "arm.m1_kg*=nan"])
def test_bad_machine_error_is_refused_before_the_flight(tmp_path, capsys, monkeypatch, spec):
    monkeypatch.chdir(tmp_path)
    code = main(["fly", "--sim", str(EXAMPLES / "rooftop-3.yaml"), "--quiet",
                 "--machine-error", spec])
    out, err = capsys.readouterr()
    assert code == 2, err
    (line,) = err.strip().splitlines()
    assert "--machine-error" in line and repr(spec) in line, line
    assert "Traceback" not in err + out
    assert os.listdir(tmp_path) == []


def test_machine_error_without_sim_is_refused(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    code = main(["fly", str(EXAMPLES / "rooftop-3.yaml"), "--connect", "udpin://127.0.0.1:0",
                 "--machine-error", "brush+60g"])
    err = capsys.readouterr().err
    assert code == 2 and "--sim" in err and len(err.strip().splitlines()) == 1
    assert os.listdir(tmp_path) == []


def test_machine_error_reaches_the_world_not_the_companion():
    from sim_bridge.world import World

    cfg = FlyConfig(mission=str(EXAMPLES / "rooftop-3.yaml"), sim=True,
                    machine_error=("pack-heavy", "brush+60g"))
    err = parse_machine_error(cfg)
    mission = load_mission(cfg.mission)
    world = World.from_mission(mission, machine_error=err)
    assert world.airframe.slider.m_c_kg == 0.62
    assert world.airframe.brush.m_n_kg == pytest.approx(mission.airframe.brush.m_n_kg + 0.06)
    assert world.nominal_airframe is mission.airframe
    assert mission.airframe.slider.m_c_kg == 0.5
