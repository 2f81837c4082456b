"""`fly --hover-trim {auto,on,off}` (companion/hover_trim.py): auto, the default, trims a settle
that has held still off its point for 5 s; the bare flag is on (from 1 s); off is gain 0, the
code path from before the trim."""

from __future__ import annotations

import argparse

import pytest

from companion.cli.fly import FlyConfig, options
from companion.cli.fly.config import _service_config
from companion.executor import HOVER_TRIM_GAIN_1_S


@pytest.mark.parametrize(("flag", "mode", "gain", "hold"), [
    ([], "auto", HOVER_TRIM_GAIN_1_S, 5.0),
    (["--hover-trim"], "on", HOVER_TRIM_GAIN_1_S, 1.0),
    (["--hover-trim", "on"], "on", HOVER_TRIM_GAIN_1_S, 1.0),
    (["--hover-trim", "off"], "off", 0.0, None),
])
def test_the_flag_sets_the_executors_hover_trim(flag, mode, gain, hold):
    p = argparse.ArgumentParser()
    options.register(p.add_subparsers(dest="cmd"))
    a = p.parse_args(["fly", "examples/rooftop-3.yaml", "--sim", *flag])
    cfg = FlyConfig.from_args(a)
    assert cfg.hover_trim == mode
    ex = _service_config(cfg).executor
    assert ex.hover_trim_gain_1_s == gain
    if hold is not None:
        assert ex.hover_trim_hold_s == hold
    assert HOVER_TRIM_GAIN_1_S > 0


def test_an_unknown_mode_is_refused(capsys):
    p = argparse.ArgumentParser()
    options.register(p.add_subparsers(dest="cmd"))
    with pytest.raises(SystemExit) as e:
        p.parse_args(["fly", "examples/rooftop-3.yaml", "--sim", "--hover-trim", "maybe"])
    assert e.value.code == 2
    assert "invalid choice: 'maybe'" in capsys.readouterr().err
