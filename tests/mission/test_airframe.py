import math

import pytest

from mission.airframe import PRESETS, load_airframe
from mission.errors import AirframeError


@pytest.mark.parametrize("name", PRESETS)
def test_presets_load(name):
    af = load_airframe(name)
    assert af.name == name


def test_table2_total_mass():
    # Table 2: m_T = 1285.3 g is the sum of the listed masses (MODEL-NOTES typo 14)
    af = load_airframe("paper-bench")
    assert af.m_T == pytest.approx(1.2853, abs=1e-9)


def test_joint_positions_and_lowest_point():
    # MODEL-NOTES: joints at (-34.80, -42.07) and (65.30, 117.81) mm; lowest point -67.1 mm
    af = load_airframe("paper-bench")
    j = af.joint_positions * 1000
    assert j[0] == pytest.approx([-34.80, -42.07], abs=0.02)
    assert j[1] == pytest.approx([65.30, 117.81], abs=0.02)
    assert j[0, 1] - af.base.h1_m * 1000 == pytest.approx(-67.1, abs=0.1)
    assert j[1, 1] - af.base.h2_m * 1000 == pytest.approx(-67.1, abs=0.1)


def test_slider_speed_from_motor_data():
    af = load_airframe("paper-bench")
    assert af.slider.max_speed_m_s == pytest.approx(2 * math.pi * 0.0064 * 20 / 60)
    assert af.slider.max_speed_m_s * 1000 == pytest.approx(13.4, abs=0.05)
    assert (af.slider.d_c_min_m, af.slider.d_c_max_m) == pytest.approx((0.02275, 0.37725))


def test_f550_carries_the_battery_as_counterweight():
    assert load_airframe("f550").slider.m_c_kg == pytest.approx(0.5)
    assert load_airframe().name == "f550"


def test_bad_file_names_field_value_reason(tmp_path):
    src = load_airframe("paper-bench").source
    text = open(src).read().replace("L1_m = 0.200", "L1_m = -0.2").replace(
        "m_c_kg = 0.100", "m_c_kg = 0.100\ncolour = 'red'")
    p = tmp_path / "bad.toml"
    p.write_text(text)
    with pytest.raises(AirframeError) as ei:
        load_airframe(p)
    msg = str(ei.value)
    assert str(p) in msg
    assert "arm.L1_m" in msg and "-0.2" in msg and "greater than 0" in msg
    assert "slider.colour" in msg and "unknown key" in msg
    assert len(ei.value.problems) == 2


def test_missing_file_and_syntax(tmp_path):
    with pytest.raises(AirframeError, match="no such file"):
        load_airframe(tmp_path / "nope.toml")
    p = tmp_path / "broken.toml"
    p.write_text("[arm\n")
    with pytest.raises(AirframeError, match="not valid TOML"):
        load_airframe(p)


def test_base_sits_ahead_of_hexacopter_centre():
    # Table 2 x_M = -50 mm is the hexacopter centre in F_M: the base is 50 mm ahead of it
    af = load_airframe("paper-bench")
    assert af.p_M_B[0] == pytest.approx(0.050)
    assert af.p_M_B[1] == pytest.approx(af.base.h_M_m)


# Table 2 of the paper, (section, key, value in the key's unit): every printed value
TABLE2 = [
    ("base", "m_M_kg", 0.245), ("arm", "m1_kg", 0.0410), ("arm", "m2_kg", 0.0513),
    ("arm", "m3_kg", 0.0710), ("arm", "m4_kg", 0.0710), ("slider", "m_s_kg", 0.260),
    ("slider", "m_c_kg", 0.100), ("brush", "m_n_kg", 0.286), ("base", "m_M1_kg", 0.080),
    ("base", "m_M2_kg", 0.080), ("base", "x_M_m", -0.050), ("arm", "L1_m", 0.200),
    ("arm", "L2_m", 0.250), ("arm", "L3_m", 0.350), ("arm", "L4_m", 0.350),
    ("slider", "L_s_m", 0.400), ("slider", "L_c_m", 0.0455), ("base", "h1_m", 0.025),
    ("base", "h2_m", 0.185), ("base", "R1_m", 0.0546), ("base", "R2_m", 0.1347),
    ("base", "phi1_deg", 230.4), ("base", "phi2_deg", 61.0),
]


@pytest.mark.parametrize("section,key,value", TABLE2)
def test_paper_bench_is_table2_exactly(section, key, value):
    af = load_airframe("paper-bench")
    assert getattr(getattr(af, section), key) == pytest.approx(value, abs=1e-12)


def test_every_airframe_parameter_carries_its_unit():
    # keys carry their unit as a suffix (mission/airframe.py), so a file reader never guesses
    af = load_airframe("paper-bench")
    units = ("_m", "_kg", "_deg", "_deg_s", "_deg_s2", "_nm", "_rpm", "_v", "_ohm", "_h",
             "_kgm2", "_n_m", "_ns_m", "_w", "_us", "_n", "_wh", "_s", "_a", "_ah", "_mah", "_hz",
             "_pa", "_m_s", "_m2", "_j", "_g_w", "_nms")
    unitless = {"name", "description", "contact_friction", "mu_f", "gear_efficiency",
                "encoder_counts_per_rev", "rotors", "cells", "reference"}
    missing = [f"{section}.{key}" for section in type(af).model_fields
               if hasattr(type(sub := getattr(af, section)), "model_fields")
               for key in type(sub).model_fields
               if key not in unitless and not key.endswith(units)]
    assert not missing, missing


def test_brush_holder_without_a_spring_is_refused(tmp_path):
    src = load_airframe("f550").source
    text = open(src).read().replace("mount_preload_n = 0.5", "mount_preload_n = 0.0").replace(
        "mount_stiffness_n_m = 10.0", "mount_stiffness_n_m = 0.0")
    p = tmp_path / "nospring.toml"
    p.write_text(text)
    with pytest.raises(AirframeError) as ei:
        load_airframe(p)
    msg = str(ei.value)
    assert str(p) in msg and "mount_travel_m" in msg and "no spring" in msg


def test_nominal_press_is_mid_travel_with_a_holder_and_half_preload_without():
    af = load_airframe("f550")
    assert af.brush.compliant
    assert af.brush.nominal_press_m == pytest.approx(0.5 / 300.0 + 0.100 / 2)
    bench = load_airframe("paper-bench")
    assert not bench.brush.compliant
    assert bench.brush.nominal_press_m == pytest.approx(0.5 * 3.0 / 300.0)

