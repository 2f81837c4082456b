"""The feedback law earns its place in flight (issue 11), on the simulator's truth: on a machine
that is not its own model (``brush+60g``) the feedback law, flying with the trim it learnt on
the first flight, halves the static law's motor imbalance η while brushing without a worse
pitch error; the companion's η (SERVO_OUTPUT_RAW) agrees with the simulator's; the learnt trim
is kept and used by the next flight; the planned lift-off keeps the composite CoG shift small.
The one-panel test mission narrowed to two strokes (as ``bench/compensation.py --quick``);
three flights, about two CPU minutes."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pytest
from sim_reference import MISSION

from companion.cli.fly import FlyConfig, fly_mission
from companion.sim_metrics import TruthRecorder, compensation_metrics
from companion.summary import read_control_csv, read_events
from mission.loader import load_mission

ERROR = ("brush+60g",)


def _fly(mission: Path, flight: Path, law: str) -> tuple[dict[str, Any], dict[str, float]]:
    rec = TruthRecorder()
    cfg = FlyConfig(mission=str(mission), sim=True, law=law, takeoff_alt=3.0, quiet=True,
                    flight_dir=str(flight), fresh=True, machine_error=ERROR)
    s = fly_mission(cfg, progress=False, world_hook=rec)
    log = read_control_csv(flight / "control.csv")
    af = load_mission(mission).airframe
    m = compensation_metrics(rec.arrays(), rec.rotor_x, rec.arm_m, log["t"], log["panel"],
                             log["phase"], m_T=af.m_T, lx_star_m=float(s["lx_star_m"]))
    return s, m


@pytest.fixture(scope="module")
def flights(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    d = tmp_path_factory.mktemp("comp")
    mission = d / "tiny-2-strokes.yaml"
    mission.write_text(MISSION.replace("width_m: 0.3", "width_m: 0.1"))
    out: dict[str, Any] = {"static": _fly(mission, d / "static", "static")}
    out["feedback-1st"] = _fly(mission, d / "feedback", "feedback")
    out["feedback"] = _fly(mission, d / "feedback", "feedback")   # the same dir: its trim
    out["dir"] = d / "feedback"
    return out


@pytest.mark.slow
def test_the_learnt_trim_is_kept_and_used_by_the_next_flight(flights):
    first, second = flights["feedback-1st"][0], flights["feedback"][0]
    assert first["machine_error"] == list(ERROR)
    assert first["learnt_at_start"] == {}
    trim = first["learnt"]["trim_d_c_m"]
    assert trim > 0.01           # the brush is heavier than modelled: counterweight further back
    assert second["learnt_at_start"]["trim_d_c_m"] == pytest.approx(trim)
    loaded = [e for e in read_events(flights["dir"] / "events.jsonl")
              if e["kind"] == "trim_loaded"]
    assert loaded and loaded[0]["trim_d_c_m"] == pytest.approx(trim)
    files = list(flights["dir"].glob("trim-*.json"))
    assert len(files) == 1
    assert json.loads(files[0].read_text())["learnt"]["trim_d_c_m"] == pytest.approx(
        second["learnt"]["trim_d_c_m"])


@pytest.mark.slow
def test_the_companions_eta_agrees_with_the_simulators(flights):
    """The summary's η (from SERVO_OUTPUT_RAW through ArduCopter's thrust curve, at the
    control loop's ticks) against the truth's (the plant's rotor thrusts, every 5 ms), RMS
    while brushing: within 10 % (or 0.003) for every law flown."""
    for law in ("static", "feedback-1st", "feedback"):
        s, m = flights[law]
        est, truth = s["rms_motor_imbalance_brushing"], m["motor_imbalance_brushing_rms"]
        assert truth > 0.005, law
        assert est == pytest.approx(truth, rel=0.10, abs=0.003), law


@pytest.mark.slow
def test_feedback_beats_static_on_a_machine_that_is_not_its_model(flights):
    """Measured (seed 0, bench/compensation.py --quick --law static --law feedback
    --machine-error brush+60g, main 8e3b943): η brushing 0.0129 against static's 0.0353
    (0.37x), free 0.0037 against 0.0305 (0.12x); the composite CoG shift 2.9 % against 5.8 % of
    L_x*; learnt trim 5.1 cm. The pitch error while brushing is mostly the contact force's fast
    changes, which the 13 mm/s slider cannot follow whatever the law: 0.335 against 0.356 deg
    (0.94x), but 1.01x one landing earlier (before cedb24c's pose correction) and 1.03x on the
    simulator before the shaped target: a few per cent either way from flight to flight, so it
    is held to no worse than 1.05x, not to a win."""
    st, fb = flights["static"][1], flights["feedback"][1]
    assert st["motor_imbalance_brushing_rms"] > 0.02        # the static law is really off
    assert fb["motor_imbalance_brushing_rms"] <= 0.5 * st["motor_imbalance_brushing_rms"]
    assert fb["motor_imbalance_free_rms"] <= 0.5 * st["motor_imbalance_free_rms"]
    assert fb["rms_pitch_err_brushing_deg"] <= 1.05 * st["rms_pitch_err_brushing_deg"]
    assert fb["rms_pitch_err_free_deg"] <= st["rms_pitch_err_free_deg"]
    assert fb["max_cog_shift_pct"] < 0.7 * st["max_cog_shift_pct"]
    # and cleans as well
    assert flights["feedback"][0]["panels"][0]["cleaned_fraction"] >= \
        flights["static"][0]["panels"][0]["cleaned_fraction"] - 0.02


@pytest.mark.slow
def test_the_planned_lift_off_keeps_the_composite_shift_small(flights):
    """After the last stroke the press is released over the time the counterweight needs, the
    contact-moment set-point (2c) following the falling force (companion/liftoff.py). Max
    composite CoG shift over the lift-off (from the release to 3 s after the brush left,
    companion/sim_metrics.py), the flight with the learnt trim: 1.17 % of L_x* (seed 0, main
    8e3b943; 1.19 % before the shaped target); 3.05 % with the brush lifted at once as before
    (the same two flights, the lift-off replaced by the old phase change: the 7 cm step of
    (2c)). Held to 1.5 %."""
    assert flights["feedback"][1]["max_lift_off_shift_pct"] <= 1.5
    # the release happened (and told its plan) once per panel segment
    lifts = [e for e in read_events(flights["dir"] / "events.jsonl") if e["kind"] == "lift_off"]
    assert lifts and all(4.0 < e["duration_s"] < 10.0 for e in lifts)


def test_the_faster_slider_what_if_is_the_f550_but_its_slider_motor(tmp_path):
    """bench/airframes/f550-fast-slider.toml (issue 11's what-if, ``bench/compensation.py
    --airframe``): ten times the slider speed at the same stall torque, every other number the
    f550's; the bench's default mission flown by it loads with it, model and machine alike."""
    import importlib.util
    import math

    from mission.airframe import load_airframe

    root = Path(__file__).resolve().parents[2]
    toml = root / "bench" / "airframes" / "f550-fast-slider.toml"
    fast, base = load_airframe(toml), load_airframe("f550")
    assert fast.slider.max_speed_m_s == pytest.approx(10 * base.slider.max_speed_m_s)
    assert fast.slider.stall_torque_nm == base.slider.stall_torque_nm
    differ = {k for k, v in fast.slider.model_dump().items() if v != getattr(base.slider, k)}
    # (the body's share of the pulley inertia, 15 × 1e-6 + 1e-7, happens to equal the f550's)
    assert differ == {"no_load_speed_rpm", "R_m_ohm", "I_p_kgm2", "encoder_counts_per_rev"}
    for sec in ("base", "arm", "brush", "servo", "cog", "hexacopter", "battery"):
        assert getattr(fast, sec) == getattr(base, sec), sec
    # K_t ≈ η_gear K_e: a physical motor, not just a faster number
    assert fast.slider.K_t == pytest.approx(fast.slider.gear_efficiency * fast.slider.K_e,
                                            rel=0.05)
    spec = importlib.util.spec_from_file_location("bench_compensation",
                                                  root / "bench" / "compensation.py")
    bench = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(bench)
    m = load_mission(bench._default_mission(tmp_path, True, str(toml)))
    assert m.airframe.name == "f550-fast-slider"
    assert math.isclose(m.airframe.slider.max_speed_m_s, fast.slider.max_speed_m_s)
