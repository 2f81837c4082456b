"""Supervisor rules as pure logic (the simulator-driven reactions are in test_fly_sim.py)."""

from __future__ import annotations

import math

import numpy as np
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


# ---- each reaction in the simulator, through its fault injection ------------------------------
from helpers.flights import OnBrush, events, fly, reactions, strokes_done  # noqa: E402


def _first(tmp, fault: str) -> dict:
    rs = [r for r in reactions(tmp) if r["fault"] == fault]
    assert rs, f"no {fault} reaction; got {[r['fault'] for r in reactions(tmp)]}"
    return rs[0]


@pytest.mark.slow
def test_sim_link_lost_stows_and_resumes(tmp_path):
    hook = OnBrush("link_loss", 6.0, delay=2.0)
    s = fly(tmp_path, hook=hook, auto_resume=True, narrow=True)
    r = _first(tmp_path, "link_lost")
    assert r["action"] == "stow_wait" and r["severity"] == "CRITICAL"
    assert s["faults"]["link_lost"] == 1
    ph = [e["phase"] for e in events(tmp_path) if e["kind"] == "phase" and e["t"] >= r["t"]]
    assert ph[0] == "paused"
    assert s["panels"][0]["status"] == "cleaned"
    done = strokes_done(tmp_path)
    assert len(done) == len(set(done)) == s["panels"][0]["strokes_planned"]


@pytest.mark.slow
def test_sim_low_battery_finishes_stroke_then_rtl(tmp_path):
    hook = OnBrush("low_battery", 0.15, delay=2.0)
    s = fly(tmp_path, panels=2, hook=hook, sorties=1)
    r = _first(tmp_path, "low_battery")
    assert r["action"] == "finish_stroke_rtl" and r["severity"] == "CRITICAL"
    ev = events(tmp_path)
    # the stroke under way when the battery went low was finished, and no other began
    started = [e for e in ev if e["kind"] == "stroke_start" and e["t"] > r["t"]]
    finished = [e for e in ev if e["kind"] == "stroke_done" and e["t"] > r["t"]]
    assert started == [] and len(finished) == 1
    assert s["ended_by"] == "rtl" and s["completed"] is False
    assert s["skipped"]["T2"] == "low battery"
    assert any(e["kind"] == "phase" and e["phase"] == "return" for e in ev)


@pytest.mark.slow
def test_sim_tilt_holds_static_then_resumes(tmp_path):
    hook = OnBrush("wind_gust", (0.0, 6.0, 0.0), 1.5, delay=3.0)
    s = fly(tmp_path, hook=hook, max_tilt_deg=4.0, narrow=True)
    r = _first(tmp_path, "tilt")
    assert r["action"] == "hold_static" and r["severity"] == "ERROR"
    ph = [e["phase"] for e in events(tmp_path) if e["kind"] == "phase" and e["t"] >= r["t"]]
    assert "hold" in ph[:2]
    assert s["faults"]["tilt"] >= 1
    assert s["panels"][0]["strokes_done"] == s["panels"][0]["strokes_planned"]


@pytest.mark.slow
@pytest.mark.parametrize(("kind", "args", "faults"), [
    ("slider_jam", (), {"slider_jam", "encoder_dropout"}),
    ("encoder_dropout", (), {"slider_jam", "encoder_dropout"}),
    ("limit_switch_stuck", ("start",), {"limit_switch"}),
])
def test_sim_slider_faults_abort_the_panel_and_continue(tmp_path, kind, args, faults):
    # the fault clears during the abort's retract, so the next panel can be cleaned
    hook = OnBrush(kind, *args, delay=2.0, then=(kind, (*args, False)) if kind != "encoder_dropout"
                   else (kind, (False,)), then_after=8.0)
    if kind == "limit_switch_stuck":
        hook.then = (kind, ("start", True, False))
    s = fly(tmp_path, panels=2, hook=hook, narrow=True)
    got = {r["fault"] for r in reactions(tmp_path)}
    assert got & faults, got
    r = next(r for r in reactions(tmp_path) if r["fault"] in faults)
    assert r["action"] == "abort_panel" and r["severity"] == "ERROR"
    p1, p2 = s["panels"]
    assert p1["status"] == "aborted" and p1["reason"]
    assert p2["status"] == "cleaned"


@pytest.mark.slow
def test_a_jam_that_stays_aborts_each_panel_instead_of_holding_for_ever(tmp_path):
    """The slider stays jammed: the first panel aborts on the stall; on the next one the
    latched fault keeps the counterweight where it stuck, the CoG bound trips as soon as the
    stroke goes on, and after max_holds_per_stroke holds the panel is aborted too (it used to
    cycle hold / resume until the flight's time bound)."""
    s = fly(tmp_path, panels=2, hook=OnBrush("slider_jam", delay=2.0), max_sim_s=900.0,
            on_device_fault="continue")
    assert s["completed"] is True
    p1, p2 = s["panels"]
    assert p1["status"] == "aborted" and p2["status"] == "aborted"
    assert "tripped 4 times" in p2["reason"]
    assert s["faults"].get("cog_bound", 0) >= 4


@pytest.mark.slow
def test_a_jam_that_stays_ends_the_cleaning_with_rtl(tmp_path):
    """The default: the first panel aborts on the stall, the slider does not recover when
    driven again, so the cleaning ends (RTL) instead of flying to the next panel jammed."""
    s = fly(tmp_path, panels=2, hook=OnBrush("slider_jam", delay=2.0), max_sim_s=900.0)
    p1, p2 = s["panels"]
    assert p1["status"] == "aborted" and s["ended_by"] == "rtl"
    assert p2["status"] == "skipped" and p2["reason"].endswith("persists")
    assert s["faults"].get("cog_bound", 0) == 0   # never brushed jammed again


@pytest.mark.slow
def test_sim_slider_fault_lands_when_configured(tmp_path):
    s = fly(tmp_path, panels=2, hook=OnBrush("slider_jam", delay=2.0), on_device_fault="land")
    assert s["panels"][0]["status"] == "aborted"
    assert s["ended_by"] == "land"
    assert s["panels"][1]["status"] == "skipped"


@pytest.mark.slow
def test_sim_gps_glitch_backs_off_and_retries(tmp_path):
    hook = OnBrush("gps_glitch", (0.0, 1.0, 0.0), 3.0, delay=2.0)
    s = fly(tmp_path, hook=hook, narrow=True)
    r = _first(tmp_path, "position_error")
    assert r["action"] == "back_off" and r["severity"] == "WARNING"
    ev = events(tmp_path)
    ph = [e["phase"] for e in ev if e["kind"] == "phase" and e["t"] >= r["t"]]
    assert ph[0] == "back_off"
    # backed off upwards: the vehicle climbed after the reaction
    from companion.summary import read_control_csv

    log = read_control_csv(tmp_path / "f" / "control.csv")
    after = (log["t"] > r["t"]) & (log["t"] < r["t"] + 4)
    before = log["t"] <= r["t"]
    assert np.min(log["d"][after]) < log["d"][before][-1] - 0.3
    assert s["panels"][0]["status"] == "cleaned"
    done = strokes_done(tmp_path)
    assert len(done) == len(set(done))
