"""`fly --no-plots`: the flight's files and summary without the PNGs (the service's
``ServiceConfig.plots``; tests/companion/test_service_unit.py flies both ways and
tests/cli/test_fly_sim.py checks the rooftop flight's PNGs)."""

from __future__ import annotations

import argparse

import pytest

from companion.cli.fly import FlyConfig, options
from companion.cli.fly.config import _service_config


@pytest.mark.parametrize(("flag", "plots"), [([], True), (["--no-plots"], False)])
def test_the_flag_reaches_the_service(flag, plots):
    p = argparse.ArgumentParser()
    options.register(p.add_subparsers(dest="cmd"))
    cfg = FlyConfig.from_args(p.parse_args(["fly", "examples/rooftop-3.yaml", "--sim", *flag]))
    assert cfg.plots is plots
    assert _service_config(cfg).plots is plots
