"""`fly --hover-trim` turns the hover set-point trim on (companion/hover_trim.py); without it
the executor's gain is 0, the code path from before the trim."""

from __future__ import annotations

import argparse

import pytest

from companion.cli.fly import FlyConfig, options
from companion.cli.fly.config import _service_config
from companion.executor import HOVER_TRIM_GAIN_1_S


@pytest.mark.parametrize(("flag", "gain"), [([], 0.0), (["--hover-trim"], HOVER_TRIM_GAIN_1_S)])
def test_the_flag_sets_the_executors_hover_trim_gain(flag, gain):
    p = argparse.ArgumentParser()
    options.register(p.add_subparsers(dest="cmd"))
    a = p.parse_args(["fly", "examples/rooftop-3.yaml", "--sim", *flag])
    cfg = FlyConfig.from_args(a)
    assert cfg.hover_trim is bool(flag)
    assert _service_config(cfg).executor.hover_trim_gain_1_s == gain
    assert HOVER_TRIM_GAIN_1_S > 0
