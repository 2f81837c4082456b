"""Supervisor rules as pure logic (the simulator-driven reactions are in test_fly_sim.py)."""

from __future__ import annotations

import math

import pytest

from companion.supervisor import Action, Fault, Limits, Observation, Severity, Supervisor


def _sup(**kw) -> Supervisor:
    return Supervisor(Limits(**kw))


@pytest.mark.parametrize(("obs", "fault", "action", "sev"), [
    (dict(link_ok=False), Fault.LINK_LOST, Action.STOW_WAIT, Severity.CRITICAL),
    (dict(in_control=False), Fault.PILOT_TAKEOVER, Action.STOW_WAIT, Severity.WARNING),
    (dict(battery_remaining=0.1), Fault.LOW_BATTERY, Action.FINISH_STROKE_RTL,
     Severity.CRITICAL),
    (dict(pitch=math.radians(20)), Fault.TILT, Action.HOLD_STATIC, Severity.ERROR),
    (dict(roll=math.radians(-20)), Fault.TILT, Action.HOLD_STATIC, Severity.ERROR),
    (dict(cog_shift_x=0.05, arm_moving=True), Fault.COG_BOUND, Action.HOLD_STATIC,
     Severity.ERROR),
    (dict(device_fault="encoder_dropout"), Fault.ENCODER_DROPOUT, Action.ABORT_PANEL,
     Severity.ERROR),
    (dict(slider_pos_m=0.1, slider_setpoint_m=0.15, at_start=True, slider_min_m=0.0227),
     Fault.LIMIT_SWITCH, Action.ABORT_PANEL, Severity.ERROR),
    (dict(near_panel=True, pos_error_m=0.5), Fault.POSITION_ERROR, Action.BACK_OFF,
     Severity.WARNING),
    (dict(near_panel=True, pos_accuracy_m=2.0), Fault.GPS_ACCURACY, Action.BACK_OFF,
     Severity.WARNING),
])
def test_each_rule_fires_once_with_its_action(obs, fault, action, sev):
    s = _sup()
    r = s.check(Observation(t=0.0, **obs))
    assert [(x.fault, x.action, x.severity) for x in r] == [(fault, action, sev)]
    assert s.check(Observation(t=0.1, **obs)) == []   # edge-triggered: no repeat
    assert s.counts[fault.value] == 1
    cleared = s.check(Observation(t=2.0))
    assert [(x.fault, x.cleared, x.action) for x in cleared] == [(fault, True, Action.NONE)]
    assert len(r[0].statustext()) <= 50


def test_nominal_is_quiet():
    s = _sup()
    for i in range(100):
        assert s.check(Observation(t=i * 0.05, pitch=0.02, roll=-0.01, battery_remaining=0.8,
                                   cog_shift_x=0.005, arm_moving=True, near_panel=True,
                                   pos_error_m=0.03, pos_accuracy_m=0.02, slider_pos_m=0.1,
                                   slider_setpoint_m=0.1, slider_min_m=0.02,
                                   slider_max_m=0.38)) == []


def test_cog_rule_off_when_not_checked_or_idle():
    s = _sup()
    assert s.check(Observation(t=0, cog_shift_x=0.08, arm_moving=True, check_cog=False)) == []
    assert s.check(Observation(t=0.1, cog_shift_x=0.08, arm_moving=False)) == []


def test_accuracy_only_matters_near_a_panel():
    s = _sup()
    assert s.check(Observation(t=0, near_panel=False, pos_accuracy_m=2.0, pos_error_m=3)) == []


def test_jam_detected_from_motion_not_from_a_short_push():
    s = _sup(jam_time_s=0.5)
    t, out = 0.0, []
    for _ in range(5):  # 0.2 s of push, not moving: too short
        out += s.check(Observation(t=t, slider_pos_m=0.1, slider_duty=0.9))
        t += 0.05
    assert out == []
    pos = 0.1
    for _ in range(30):  # moving 5 mm/s: fine
        pos += 0.00025
        out += s.check(Observation(t=t, slider_pos_m=pos, slider_duty=0.9))
        t += 0.05
    assert out == []
    for _ in range(30):  # stuck
        out += s.check(Observation(t=t, slider_pos_m=pos, slider_duty=0.9))
        t += 0.05
    assert [r.fault for r in out] == [Fault.SLIDER_JAM]
    assert out[0].action is Action.ABORT_PANEL


def test_limit_switch_expected_at_the_end_is_fine():
    s = _sup()
    assert s.check(Observation(t=0, slider_pos_m=0.0228, slider_setpoint_m=0.0228,
                               slider_min_m=0.0227, at_start=True)) == []


def test_limits_from_airframe():
    from mission.airframe import load_airframe
    af = load_airframe("f550")
    lim = Limits.for_airframe(af, max_tilt_rad=0.1)
    assert lim.eps_lower_m == af.cog.eps_lower_m and lim.eps_upper_m == af.cog.eps_upper_m
    assert lim.max_tilt_rad == 0.1
