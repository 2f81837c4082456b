"""`fly --flavor`: --sim flies the ArduCopter simulator unless told; --connect takes the firmware
the autopilot's HEARTBEAT names. Against PX4 SITL the old default (arducopter for both) asked
PX4 for EKF_STATUS_REPORT and MOT_* parameters and never got ready ("vehicle not ready after
120 s: ekf_position"; tests/companion/test_real_px4.py)."""

from __future__ import annotations

import argparse

import pytest

from companion.cli.fly import FlyConfig, options


@pytest.mark.parametrize(("args", "flavor"), [
    (["--sim"], "arducopter"),
    (["--sim", "--flavor", "px4"], "px4"),
    (["--connect", "udpin://0.0.0.0:14540"], None),
    (["--connect", "udpin://0.0.0.0:14540", "--flavor", "px4"], "px4"),
    (["--connect", "tcp://127.0.0.1:5760", "--flavor", "arducopter"], "arducopter"),
])
def test_the_flavour_is_the_heartbeats_unless_given(args, flavor):
    p = argparse.ArgumentParser()
    options.register(p.add_subparsers(dest="cmd"))
    cfg = FlyConfig.from_args(p.parse_args(["fly", "examples/rooftop-3.yaml", *args]))
    assert cfg.flavor == flavor
