"""The feedback law (issue 11): the static law (2)+(4)+(2c) as feed-forward plus a slow
integral trim driving the measured η to zero, learnt per airframe and reused."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from companion.contracts import ContactLoad, LawInputs
from companion.laws import (
    FeedbackSliderLaw,
    LawSettings,
    StaticSliderLaw,
    StrokeFeedbackSliderLaw,
    make_law,
)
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


LOAD = ContactLoad(1.0, math.radians(20))


def _brush(fb: FeedbackSliderLaw, t0: float, seconds: float, eta, strokes: int = 1, **kw):
    """``strokes`` strokes of ``seconds`` of brushing each (CLEAN: over the panel, a contact
    load) at 50 Hz from ``t0``, one period of lifting between them (REPOSITION: a contact load,
    not over the panel), η = ``eta(t)`` (or a constant); then one period off the panel (the
    brush lifted: the panel's mean is learnt). Returns (the last brushing set-point, the time
    after)."""
    kw.setdefault("contact", LOAD)
    f = eta if callable(eta) else (lambda _t, e=eta: e)
    n = round(seconds * 50)
    out = None
    t = t0
    for _ in range(strokes):
        for _k in range(n):
            out = fb.setpoint(_in(t, f(t), plan_d_c=0.2, **kw))
            t += 0.02
        fb.setpoint(_in(t, f(t), plan_d_c=0.2, **{**kw, "over_panel": False}))
        t += 0.02
    fb.setpoint(_in(t, f(t), plan_d_c=0.2, over_panel=False))
    return out, t + 0.02


def test_a_forward_cog_moves_the_counterweight_back_by_the_integrators_step():
    fb = FeedbackSliderLaw(AF, LawSettings(trim_omega=0.15))
    eta = 0.01                                      # front rotors harder: CoG forward
    d0 = fb.setpoint(_in(0.0, eta, plan_d_c=0.2, contact=LOAD)).d_c_m
    out, t = _brush(fb, 0.02, 20.0, eta)
    assert out.law == "feedback"
    assert out.d_c_m == pytest.approx(d0)           # held along the strokes: nothing yet
    # the step of d(Δd)/dt = ω M R η / m_c closed over T = 20 s − the 1 s of settling
    T = 20.0 - FeedbackSliderLaw.SETTLE_S
    assert fb.trim_m == pytest.approx((1 - math.exp(-0.15 * T)) * GAIN * eta, rel=2e-3)
    # the counterweight goes there at half the slider's top speed, then stays
    v = 0.5 * AF.slider.max_speed_m_s
    sp = [fb.setpoint(_in(t + 0.02 * k, None, plan_d_c=0.2)).d_c_m for k in range(1, 301)]
    assert sp[0] - 0.2 < 4 * v * 0.02
    assert np.all(np.diff(sp) <= v * 0.02 + 1e-12)
    assert sp[-1] - 0.2 == pytest.approx(fb.trim_m, rel=1e-9)     # d_c grows = backwards


def test_a_part_that_changes_sign_with_the_stroke_is_not_learnt():
    """Up and down strokes of a panel: ±0.02 of η (the slider's lag, the brush's drag) on a
    machine with no CoG error. The first version's continuous trim followed it (−2.6 cm on the
    nominal f550); the panel's mean does not."""
    fb = FeedbackSliderLaw(AF)
    _brush(fb, 0.0, 10.0, lambda t: 0.02 if (t % 20.04) < 10.0 else -0.02, strokes=4)
    assert abs(fb.trim_m) < 1e-4


@pytest.mark.parametrize("kw", [{"over_panel": False}, {"held": True},
                                {"in_control": False}, {"eta_none": True},
                                {"contact": None}])
def test_it_learns_only_while_brushing_in_control(kw):
    fb = FeedbackSliderLaw(AF)
    eta = None if kw.pop("eta_none", False) else 0.02
    out, _ = _brush(fb, 0.0, 20.0, eta, **kw)
    assert fb.trim_m == 0.0
    assert out.law == "static"


def test_too_short_a_brushing_or_a_gap_teaches_nothing():
    fb = FeedbackSliderLaw(AF)
    _brush(fb, 0.0, FeedbackSliderLaw.MIN_WINDOW_S, 0.02)    # less the 1 s of settling
    assert fb.trim_m == 0.0
    fb.setpoint(_in(100.0, 0.02, contact=LOAD))
    for k in range(10):                             # 10 periods 5 s apart (paused)
        fb.setpoint(_in(105.0 + 5 * k, 0.02, contact=LOAD))
    fb.setpoint(_in(200.0, 0.02, over_panel=False))
    assert fb.trim_m == 0.0


def test_anti_windup_at_the_rail_end():
    fb = FeedbackSliderLaw(AF)
    hi = AF.slider.d_c_max_m
    ff = StaticSliderLaw(AF).setpoint(_in(0.0, 0.0, contact=LOAD)).d_c_m
    fb.trim_m = fb._applied = hi - ff              # at the end: η asking further back
    out, _ = _brush(fb, 0.0, 20.0, 0.05)
    assert out.d_c_m == pytest.approx(hi)
    assert fb.trim_m == pytest.approx(hi - ff)      # not counted
    _brush(fb, 30.0, 20.0, -0.05)                   # η the other way is learnt at once
    assert fb.trim_m < hi - ff


def test_closed_loop_learns_the_machines_error():
    """A machine whose CoG needs the counterweight 3 cm further back than the model says:
    η = (d* − d) / (M R / m_c) with the slider following at its speed, plus ±0.02 that
    changes sign with each 10 s stroke. Over three panels of four strokes the trim converges
    to 3 cm within 1 %."""
    fb = FeedbackSliderLaw(AF, LawSettings(trim_omega=0.15))
    st = StaticSliderLaw(AF)
    d_static = st.setpoint(_in(0.0, 0.0, contact=LOAD)).d_c_m
    d_true = d_static + 0.03
    vmax = AF.slider.max_speed_m_s
    d = d_static
    t = 0.0
    for _panel in range(3):
        for stroke in range(4):                     # 4 strokes of 10 s, lifting between
            sign = 0.02 if stroke % 2 == 0 else -0.02
            for _k in range(500):
                eta = (d_true - d) / GAIN + sign
                sp = fb.setpoint(_in(t, eta, plan_d_c=0.2, contact=LOAD)).d_c_m
                d += max(-vmax * 0.02, min(vmax * 0.02, sp - d))
                t += 0.02
            fb.setpoint(_in(t, 0.0, plan_d_c=0.2, contact=LOAD, over_panel=False))
            t += 0.02
        for _k in range(500):                       # 10 s retract and transit
            sp = fb.setpoint(_in(t, 0.0, plan_d_c=0.2, over_panel=False)).d_c_m
            d += max(-vmax * 0.02, min(vmax * 0.02, sp + d_static - 0.2 - d))
            t += 0.02
    assert fb.trim_m == pytest.approx(0.03, rel=0.01)


def test_the_learnt_trim_is_used_from_the_first_period(tmp_path):
    fb = FeedbackSliderLaw(AF)
    _brush(fb, 0.0, 20.0, 0.01)
    assert fb.trim_m > 0.005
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


def _strokes(fb: FeedbackSliderLaw, t: float, eta, n: int = 4, seconds: float = 10.0,
             d0: float | None = None, planned: bool = True):
    """``n`` strokes of ``seconds`` each, forward and back in turn (``stroke_dir`` +1, −1),
    each after 3 s of settling and until the slider is at its set-point (the executor waits
    for it), then the brush off the panel. η = ``eta(time into the stroke, dir, d)`` with the
    counterweight ``d`` following the set-point at the slider's speed from ``d0`` (or the
    set-point itself); ``planned``: the law is told the time left of each stroke. Returns
    (set-points per direction at each stroke's middle and end, t, d)."""
    vmax = AF.slider.max_speed_m_s
    d = d0
    ends: dict[int, float] = {}
    for k in range(n):
        sdir = 1 if k % 2 == 0 else -1
        for j in range(10**4):   # settle / reposition (3 s at least), then the stroke waits
            sp = fb.setpoint(_in(t, 0.0, plan_d_c=0.2, contact=LOAD, over_panel=False,
                                 stroke_dir=sdir)).d_c_m   # for the slider (On-During)
            t += 0.02
            if d is None or (j >= 150 and abs(sp - d) < 1e-3):
                break
            d += max(-vmax * 0.02, min(vmax * 0.02, sp - d))
        n_p = round(seconds * 50)
        for j in range(n_p):
            e = eta(0.02 * j, sdir, d)
            left = seconds - 0.02 * j if planned else None
            sp = fb.setpoint(_in(t, e, plan_d_c=0.2, contact=LOAD, stroke_dir=sdir,
                                 stroke_left_s=left)).d_c_m
            d = sp if d is None else d + max(-vmax * 0.02, min(vmax * 0.02, sp - d))
            t += 0.02
            if j == n_p // 2:
                ends[2 * sdir] = sp
        ends[sdir] = sp
    fb.setpoint(_in(t, 0.0, plan_d_c=0.2, over_panel=False))
    return ends, t + 0.02, d


def test_the_part_that_changes_sign_with_the_stroke_is_learnt_per_direction():
    """η = 0.004 + 0.015 × stroke_dir (a CoG error plus the drag that follows the brush's
    direction): the panel's mean per direction splits into the common trim and the
    direction's part, each the integrator's step over the panel's brushing."""
    fb = StrokeFeedbackSliderLaw(AF, LawSettings(trim_omega=0.15))
    ff = StaticSliderLaw(AF).setpoint(_in(0.0, 0.0, contact=LOAD)).d_c_m
    _strokes(fb, 0.0, lambda _t, s, _d: 0.004 + 0.015 * s)
    k = (1 - math.exp(-0.15 * 4 * (10.0 - FeedbackSliderLaw.SETTLE_S))) * GAIN
    assert fb.trim_m == pytest.approx(k * 0.004, rel=2e-3)
    assert fb.stroke_trim_m == pytest.approx(k * 0.015, rel=2e-3)
    assert fb.learnt() == {"trim_d_c_m": fb.trim_m, "stroke_trim_d_c_m": fb.stroke_trim_m}
    # the next panel: the counterweight further back by the direction's part while the brush
    # goes forward (its drag pitches the nose down), further forward while it goes back
    trim, part = fb.trim_m, fb.stroke_trim_m
    ends, _, _ = _strokes(fb, 100.0, lambda _t, _s, _d: 0.0, n=2, planned=False)
    assert ends[1] == pytest.approx(ff + trim + part, abs=1e-9)
    assert ends[-1] == pytest.approx(ff + trim - part, abs=1e-9)
    # told when each stroke ends, the part goes out over its last seconds (at half the
    # slider's speed): at the end of the panel's last stroke only the contact-moment step
    # (2c) is left for the slider
    ends, _, _ = _strokes(fb, 200.0, lambda _t, _s, _d: 0.0, n=2)
    assert ends[2] == pytest.approx(ff + trim + part, abs=1e-9)
    assert ends[-2] == pytest.approx(ff + trim - part, abs=1e-9)
    assert ends[1] == pytest.approx(ff + trim, abs=2e-4)
    assert ends[-1] == pytest.approx(ff + trim, abs=2e-4)


def test_one_way_only_teaches_no_direction_part():
    fb = StrokeFeedbackSliderLaw(AF)
    for k in range(2):   # two panels brushed forward only
        t0 = 100.0 * k
        for j in range(500):
            fb.setpoint(_in(t0 + 0.02 * j, 0.01, plan_d_c=0.2, contact=LOAD, stroke_dir=1))
        fb.setpoint(_in(t0 + 10.0, 0.0, plan_d_c=0.2, over_panel=False))
    assert fb.stroke_trim_m == 0.0 and fb.trim_m > 0.005


def test_closed_loop_learns_the_cog_error_and_the_direction_part():
    """A machine that needs the counterweight 3 cm further back than the model says, plus a
    drag worth ±0.015 of η that follows the stroke's direction; the slider follows at its
    speed (the direction's part goes in as each stroke starts: 2.4 cm take 1.8 s). Over four
    panels of four strokes the trim converges to 3 cm and the direction part to
    0.015 M R / m_c, each within 2 %, and the last panel's η while brushing (from each
    stroke's 3rd second until its part goes out again) is under 0.002."""
    fb = StrokeFeedbackSliderLaw(AF, LawSettings(trim_omega=0.15))
    d_static = StaticSliderLaw(AF).setpoint(_in(0.0, 0.0, contact=LOAD)).d_c_m
    seen: list[float] = []

    def eta(tau, s, d):
        e = (d_static + 0.03 + s * 0.015 * GAIN - d) / GAIN
        if 3.0 < tau < 6.0:   # the part in (1.8 s) and before it goes out (the last 3.6 s)
            seen.append(abs(e))
        return e
    d = d_static
    for panel in range(4):
        seen.clear()
        _, _, d = _strokes(fb, 100.0 * panel, eta, d0=d)
    assert fb.trim_m == pytest.approx(0.03, rel=0.02)
    assert fb.stroke_trim_m == pytest.approx(0.015 * GAIN, rel=0.02)
    assert max(seen) < 0.002


def test_feedback_without_the_direction_part_ignores_the_strokes_direction():
    """``feedback`` (not ``feedback-stroke``) learns the panel's mean only: the same η split by
    direction gives the plain mean's step and no direction part, applied or learnt."""
    fb = FeedbackSliderLaw(AF, LawSettings(trim_omega=0.15,
                                           learnt={"stroke_trim_d_c_m": 0.02}))
    ends, _, _ = _strokes(fb, 0.0, lambda _t, s, _d: 0.004 + 0.015 * s)
    k = (1 - math.exp(-0.15 * 4 * (10.0 - FeedbackSliderLaw.SETTLE_S))) * GAIN
    assert fb.trim_m == pytest.approx(k * 0.004, rel=2e-3)
    assert fb.learnt() == {"trim_d_c_m": fb.trim_m}
    assert ends[2] == ends[-2] == ends[1] == ends[-1]


def test_a_mean_eta_below_the_witness_resolution_teaches_nothing():
    """The model's own machine brushes with a small bias of η (nominal f550: −0.0006, its
    drag); a trim following it (−1.6 mm) raised η free 12 % over static's. Within
    ETA_RESOLUTION the law stays the static law; just above it, it steps."""
    fb = FeedbackSliderLaw(AF)
    _brush(fb, 0.0, 20.0, -0.0006)
    assert fb.trim_m == 0.0
    _brush(fb, 0.0, 20.0, 1.5 * FeedbackSliderLaw.ETA_RESOLUTION)
    assert fb.trim_m > 0.0
