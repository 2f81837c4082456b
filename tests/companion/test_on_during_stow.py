"""On-During when the arm moves between strokes and stows (companion/loops.py): the joints wait
while the counterweight is more than ``follow_lag_m`` behind its set-point. After a panel the
slider sits at the contact-moment set-point (2c), ~7 cm forward of where the stowing arm needs
it; an arm that set off at once would outrun it all the way in (η +0.03 for 12 s on the f550,
measured), one that waits leaves it within the lag bound after the wait."""

from __future__ import annotations

import asyncio
import math

import numpy as np

from companion.contracts import ArmContext, ContactLoad, Phase
from companion.laws import make_law
from companion.loops import ArmController, stow_pose
from mission.airframe import load_airframe
from mission.kinematics import servo_to_link
from sim_bridge.sim_hw import standalone_sim_hardware
from tests.companion.test_control import _LeaningVehicle

AF = load_airframe("f550")


def test_a_stow_waits_for_the_counterweight_then_keeps_it_close():
    async def go() -> tuple[list[float], list[float], list[float]]:
        now = [0.0]
        hw = standalone_sim_hardware(AF, clock=lambda: now[0], prehomed=True)
        arm = ArmController(AF, hw, _LeaningVehicle(None), law=make_law("static", AF))
        arm.contact_loads = {"P": ContactLoad(1.0, math.radians(20))}
        q_panel = np.asarray(servo_to_link(np.radians([70.0, 75.0])), float)
        arm.q_cmd = q_panel.copy()
        arm.set_context(ArmContext(Phase.CLEAN, "P", "1/1", True, 1))

        def tick() -> None:
            now[0] += arm.dt
            arm.tick(now[0])
        for _ in range(round(40 / arm.dt)):          # the slider at (2c)'s set-point
            tick()
        assert abs(arm.snap.d_c - arm.snap.d_sp) < arm.slider_tol
        arm.set_context(ArmContext(Phase.RETRACT, "P", "1/1", False))
        fut = arm._new_motion("move", target=stow_pose(AF))
        lag, moved, t = [], [], []
        while not fut.done() and now[0] < 120.0:
            tick()
            lag.append(abs(arm.snap.d_c - arm.snap.d_sp))
            moved.append(float(np.max(np.abs(arm.q_cmd - q_panel))))
            t.append(now[0])
        hw.close()
        assert fut.done()
        return lag, moved, t

    lag, moved, t = asyncio.run(go())
    lag_a, moved_a = np.array(lag), np.array(moved)
    assert lag_a[0] > 0.05                            # (2c) off: the set-point jumped ~7 cm
    # the first tick still saw the slider at (2c)'s set-point (the law runs after the joints):
    # one On-During step; then the joints wait for the counterweight
    start = int(np.argmax(moved_a > moved_a[0] + 1e-9))
    assert moved_a[0] < 2e-3
    assert start > 0 and lag_a[start - 1] <= 0.0105
    assert t[start] - t[0] > 3.0                      # ~7 cm at 13.4 mm/s
    assert lag_a[start:].max() < 0.012                # and it stays close all the way in
    assert moved_a[-1] > 0.3                          # stowed
