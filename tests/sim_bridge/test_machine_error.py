"""Machine error (sim_bridge/machine_error.py): each preset changes what it says in the
simulator's truth (masses, CoGs) and leaves the companion's airframe nominal."""

from __future__ import annotations

import math

import numpy as np
import pytest

from mission.airframe import load_airframe
from mission.cog import component_cogs
from sim_bridge.machine_error import MACHINE_ERRORS, MachineErrorSpecError, machine_error
from sim_bridge.world import World

AF = load_airframe("f550")


def _world(*specs: str) -> World:
    return World(AF, machine_error=list(specs))


def test_nominal_world_is_the_model():
    w = _world()
    assert w.machine_error.nominal
    assert w.airframe is w.nominal_airframe is AF


@pytest.mark.parametrize(("name", "path", "expect"), [
    ("brush+60g", ("brush", "m_n_kg"), AF.brush.m_n_kg + 0.060),
    ("pack-heavy", ("slider", "m_c_kg"), 0.62),
    ("link-mass+20%", ("arm", "m3_kg"), AF.arm.m3_kg * 1.2),
])
def test_mass_presets_change_the_truth_only(name, path, expect):
    w = _world(name)
    truth = getattr(getattr(w.airframe, path[0]), path[1])
    assert truth == pytest.approx(expect, abs=1e-12)
    # the companion's model: the world's nominal airframe and the file are untouched
    assert getattr(getattr(w.nominal_airframe, path[0]), path[1]) == \
        getattr(getattr(AF, path[0]), path[1])
    assert getattr(getattr(load_airframe("f550"), path[0]), path[1]) != pytest.approx(expect)
    # the physics flies the truth: the vehicle's payload mass is the truth's m_T
    assert w.vehicle.m_pay == pytest.approx(w.airframe.m_T)
    assert w.airframe.m_T > AF.m_T + 0.01


def test_rail_cog_moves_the_payload_cog_forward():
    w0, w1 = _world(), _world("rail-cog+15mm")
    assert w1.airframe.slider.rail_cog_m[0] == pytest.approx(AF.slider.rail_cog_m[0] + 0.015)
    assert w1.airframe.m_T == pytest.approx(AF.m_T)
    # payload CoG in F_B (eq 1): the rail's 260 g moved 15 mm forward
    dx = w1.arm.cog_body[0] - w0.arm.cog_body[0]
    assert dx == pytest.approx(AF.slider.m_s_kg * 0.015 / AF.m_T, rel=1e-6)


def test_body_cog_offset_moves_the_composite_cog_not_the_payload():
    w0, w1 = _world(), _world("body-cog+8mm")
    assert w1.airframe == AF                      # no airframe field changes
    assert w1.arm.cog_body == w0.arm.cog_body     # the payload is the same
    m = w1.vehicle.mass
    dx = w1.vehicle.composite_cog_body[0] - w0.vehicle.composite_cog_body[0]
    assert dx == pytest.approx(AF.hexacopter.mass_kg * 0.008 / m, rel=1e-9)


def test_body_cog_offset_loads_the_rotors_in_hover():
    """The carrier's CoG forward: the hovering rotors carry a nose-up moment m g x."""
    out = {}
    for name in ((), ("body-cog+8mm",)):
        w = _world(*name)
        w.vehicle.place((0.0, 0.0, -2.0), airborne=True)
        w.vehicle.set_armed(True)
        w.advance(15.0)
        f = np.asarray(w.vehicle.rotor_thrusts)
        x = np.array([p[0] for p in w.vehicle.rotor_positions])
        out[name] = float(f @ x)                   # rotors' pitch moment, N m
    dm = out[("body-cog+8mm",)] - out[()]
    assert dm == pytest.approx(AF.hexacopter.mass_kg * 9.80665 * 0.008, rel=0.05)


def test_wet_brush_accrues_only_in_contact():
    w = _world("wet-brush")
    assert w.wet_brush is not None
    m0 = w.vehicle.m_pay
    w.advance(2.0)                                 # no panel: dry
    assert w.wet_brush.added_kg == 0.0 and w.vehicle.m_pay == m0
    w.arm.in_contact = True                        # the contact flag the hook reads
    for _ in range(round(5.0 / w.dt)):
        w.wet_brush(w)
    assert w.wet_brush.added_kg == pytest.approx(0.010, abs=1e-9)   # 2 g/s x 5 s
    # applied in steps of 1 g: the truth lags the water taken up by less than a gram
    assert w.airframe.brush.m_n_kg == pytest.approx(AF.brush.m_n_kg + 0.010, abs=1.001e-3)
    assert w.vehicle.m_pay == pytest.approx(w.airframe.m_T, abs=1e-12)
    assert w.vehicle.m_pay > AF.m_T + 0.008
    assert w.nominal_airframe.brush.m_n_kg == AF.brush.m_n_kg
    # the arm plant's CoG has the water in it: the brush's lever times the added mass
    masses, _, _ = component_cogs(w.airframe, np.array([w.arm.q_a]), w.arm.d_c)
    assert sum(w.arm._masses) == pytest.approx(float(np.sum(masses)))
    assert sum(w.arm._masses) == pytest.approx(w.airframe.m_T)
    for _ in range(round(60.0 / w.dt)):
        w.wet_brush(w)
    assert w.wet_brush.added_kg == pytest.approx(0.040)            # the cap


def test_presets_compose_and_overrides_parse():
    e = machine_error(["brush+60g", "brush.m_n_kg+=0.01", "slider.rail_cog_m.z=-0.05",
                       "body_cog_x_m=0.004", "body-cog+8mm"])
    af = e.apply(AF)
    assert af.brush.m_n_kg == pytest.approx(AF.brush.m_n_kg + 0.07)
    assert af.slider.rail_cog_m[1] == -0.05
    assert e.body_cog_m == pytest.approx((0.012, 0.0))
    assert e.describe().startswith("brush+60g, brush.m_n_kg+=0.01")
    assert set(MACHINE_ERRORS) >= {"brush+60g", "rail-cog+15mm", "pack-heavy",
                                   "link-mass+20%", "body-cog+8mm", "wet-brush"}


@pytest.mark.parametrize(("spec", "says"), [
    ("brush+70g", "not a preset"),
    ("brush.mass=1", "no brush.mass"),
    ("brush.m_n_kg=heavy", "not a number"),
    ("brush.m_n_kg=nan", "not finite"),
    ("brush.m_n_kg.x=1", "no .x / .z"),
    ("wet_brush_g_per_s=-1", ">= 0"),
])
def test_bad_specs_are_one_clear_error(spec, says):
    with pytest.raises(MachineErrorSpecError, match=says.replace(".", r"\.")):
        machine_error([spec])


def test_an_impossible_machine_is_refused():
    with pytest.raises(MachineErrorSpecError, match="no valid airframe"):
        World(AF, machine_error=["brush.m_n_kg=9"])
    assert math.isfinite(AF.m_T)
