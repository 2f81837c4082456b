"""The feedback law (issue 11): the static law (2)+(4)+(2c) as feed-forward plus a slow
integral trim driving the measured η to zero, learnt per airframe and reused."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from companion.contracts import ContactLoad, LawInputs
from companion.laws import FeedbackSliderLaw, LawSettings, StaticSliderLaw, make_law
from companion.trim import airframe_digest, load_learnt, save_learnt, trim_path
from mission.airframe import load_airframe
from mission.kinematics import servo_to_link

AF = load_airframe("f550")
Q = servo_to_link(np.radians([105.0, 115.0]))
GAIN = AF.total_flight_mass_kg * AF.hexacopter.arm_length_m / AF.slider.m_c_kg   # m per η


def _in(t: float, eta: float | None, **kw) -> LawInputs:
    kw.setdefault("over_panel", True)
    return LawInputs(t=t, q_a=Q, pitch=0.0, pitch_rate=0.0, eta=eta, **kw)


def test_without_error_it_is_the_static_law():
    fb, st = FeedbackSliderLaw(AF), StaticSliderLaw(AF)
    load = ContactLoad(1.0, math.radians(20))
    for k in range(100):
        a = fb.setpoint(_in(0.02 * k, 0.0, contact=load, plan_d_c=0.2))
        b = st.setpoint(_in(0.02 * k, 0.0, contact=load, plan_d_c=0.2))
        assert a.d_c_m == pytest.approx(b.d_c_m, abs=1e-12)
        assert a.cog_ref_m == b.cog_ref_m            # (2c)'s deliberate CoG offset
    assert fb.learnt() == {"trim_d_c_m": 0.0}


def test_a_forward_cog_moves_the_counterweight_back_at_the_stated_rate():
    fb = FeedbackSliderLaw(AF, LawSettings(trim_omega=0.15))
    eta = 0.01                                      # front rotors harder: CoG forward
    d0 = fb.setpoint(_in(0.0, eta, plan_d_c=0.2)).d_c_m
    for k in range(1, 501):                         # 10 s at 50 Hz
        out = fb.setpoint(_in(0.02 * k, eta, plan_d_c=0.2))
    assert out.law == "feedback"
    # d(trim)/dt = ω M R η / m_c (below the rate bound, half the slider's 13.4 mm/s)
    assert 0.15 * GAIN * eta < 0.5 * AF.slider.max_speed_m_s
    assert fb.trim_m == pytest.approx(0.15 * GAIN * eta * 10.0, rel=1e-6)
    assert out.d_c_m - d0 == pytest.approx(fb.trim_m, rel=1e-6)     # d_c grows = backwards
    big = FeedbackSliderLaw(AF)
    for k in range(501):
        big.setpoint(_in(0.02 * k, 0.5, plan_d_c=0.2))
    assert big.trim_m == pytest.approx(0.5 * AF.slider.max_speed_m_s * 10.0, rel=1e-6)


@pytest.mark.parametrize("kw", [{"over_panel": False}, {"held": True},
                                {"in_control": False}, {"eta_none": True}])
def test_it_learns_only_at_a_panel_in_control(kw):
    fb = FeedbackSliderLaw(AF)
    eta = None if kw.pop("eta_none", False) else 0.02
    for k in range(200):
        out = fb.setpoint(_in(0.02 * k, eta, plan_d_c=0.2, **kw))
    assert fb.trim_m == 0.0
    assert out.law == "static"


def test_a_gap_in_the_periods_is_not_integrated():
    fb = FeedbackSliderLaw(AF)
    fb.setpoint(_in(0.0, 0.02))
    fb.setpoint(_in(5.0, 0.02))                     # 5 s without a period (paused)
    assert fb.trim_m == 0.0


def test_anti_windup_at_the_rail_end():
    fb = FeedbackSliderLaw(AF)
    hi = AF.slider.d_c_max_m
    for k in range(3000):                           # 60 s pushing backwards at the end
        out = fb.setpoint(_in(0.02 * k, 0.05, plan_d_c=hi - 0.01))
    assert out.d_c_m == pytest.approx(hi)
    assert fb.trim_m <= 0.01 + 0.5 * AF.slider.max_speed_m_s * 0.02 + 1e-12
    # and it unwinds at once when η changes sign
    t = 60.0
    before = fb.trim_m
    for _ in range(50):
        t += 0.02
        out = fb.setpoint(_in(t, -0.05, plan_d_c=hi - 0.01))
    assert fb.trim_m < before and out.d_c_m < hi


def test_closed_loop_learns_the_machines_error():
    """A machine whose CoG needs the counterweight 3 cm further back than the model says:
    η = (d* − d) / (M R / m_c) with the slider following at its speed. The trim converges to
    3 cm within 1 %, in about five time constants (1/ω = 6.7 s), and η to zero."""
    fb = FeedbackSliderLaw(AF, LawSettings(trim_omega=0.15))
    st = StaticSliderLaw(AF)
    d_static = st.setpoint(_in(0.0, 0.0, plan_d_c=0.2)).d_c_m
    d_true = d_static + 0.03
    d = d_static
    vmax = AF.slider.max_speed_m_s
    for k in range(2500):                           # 50 s
        eta = (d_true - d) / GAIN
        sp = fb.setpoint(_in(0.02 * k, eta, plan_d_c=0.2)).d_c_m
        d += max(-vmax * 0.02, min(vmax * 0.02, sp - d))
    assert fb.trim_m == pytest.approx(0.03, rel=0.01)
    assert abs((d_true - d) / GAIN) < 2e-4


def test_the_learnt_trim_is_used_from_the_first_period(tmp_path):
    fb = FeedbackSliderLaw(AF)
    for k in range(500):
        fb.setpoint(_in(0.02 * k, 0.01, plan_d_c=0.2))
    path = trim_path(tmp_path, AF)
    assert path.name.startswith("trim-f550") and path.suffix == ".json"
    assert save_learnt(path, AF, "feedback", fb.learnt())
    learnt, why = load_learnt(path, AF, "feedback")
    assert why == "" and learnt == pytest.approx(fb.learnt())
    nxt = make_law("feedback", AF, LawSettings(learnt=learnt))
    first = nxt.setpoint(_in(0.0, None, over_panel=False, plan_d_c=0.2))
    assert first.d_c_m == pytest.approx(0.2 + fb.trim_m)
    assert nxt.learnt() == pytest.approx(fb.learnt())


def test_a_trim_of_another_model_or_law_is_not_used(tmp_path):
    path = trim_path(tmp_path, AF)
    assert load_learnt(path, AF, "feedback") == ({}, "none yet")
    save_learnt(path, AF, "feedback", {"trim_d_c_m": 0.02})
    other = AF.model_copy(update={"slider": AF.slider.model_copy(update={"m_c_kg": 0.6})})
    assert airframe_digest(other) != airframe_digest(AF)
    assert load_learnt(path, other, "feedback")[1].startswith(f"{path.name} is for another")
    assert "learnt by law 'feedback'" in load_learnt(path, AF, "paper")[1]
    path.write_text("{not json")
    assert "unreadable" in load_learnt(path, AF, "feedback")[1]
    path.write_text(json.dumps({"airframe_digest": airframe_digest(AF), "law": "feedback",
                                "learnt": {"trim_d_c_m": "nan"}}))
    assert "non-finite" in load_learnt(path, AF, "feedback")[1]
    assert not save_learnt(path, AF, "static", {})
