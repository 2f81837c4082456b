"""The arm plant's per-step kernel (``sim_bridge.arm_kernel``): the numba-compiled path and the
plain-Python path compute the same plant, the plain path is what runs first and without numba,
and a coupled arm follows its vehicle's switch (its kernel reads the vehicle's arrays)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from mission.airframe import load_airframe
from sim_bridge import arm_kernel as ak
from sim_bridge import vehicle_kernel as vk
from sim_bridge.contracts import PositionTarget
from sim_bridge.sim_hw import sim_hardware, standalone_sim_hardware
from sim_bridge.world import Panel, World


def _segment(compiled: bool, monkeypatch: pytest.MonkeyPatch, arm_compiled: bool | None = None
             ) -> list[list[float]]:
    """On station at 2 m, the brush pressed where two panels meet, the arm swinging, the
    slider driven both ways, a servo stalled for a while, the slider jammed for a while and
    moved from outside once, and the brush lifted off: the kernel's branches (servo stalled,
    the slider's stiction and jam, contact on two panels at once, the loads' release, a state
    written by others) run. The arm's state every 5 steps, then the contact paths."""
    arm_compiled = compiled if arm_compiled is None else arm_compiled
    monkeypatch.setattr(vk, "ENABLED", compiled)
    monkeypatch.setattr(vk, "COMPILE_AFTER_S", 0.0)   # from the first step
    monkeypatch.setattr(ak, "COMPILE_AFTER_S", 0.0 if arm_compiled else math.inf)
    w = World(load_airframe("f550"), gps_error_m=0.02, turbulence_m_s=0.3, seed=5)
    w.advance(w.sensors.ekf_delay_s)
    assert w.arm._compiled is arm_compiled and w.vehicle._compiled is compiled
    w.vehicle.set_armed(True)
    w.vehicle.set_target(PositionTarget(pos_ned=np.array([0.0, 0.0, -2.0])))
    w.advance(5.0)
    b = np.array(w.arm.brush_ned)
    proto = Panel("A", (0.0, 0.0, 0.0), math.pi, math.radians(10), 1.0, 1.2)
    corner = b - proto.surface_point(1.0, 0.3, -0.006)   # the seam at the brush
    w.add_panel(Panel("A", tuple(corner), math.pi, math.radians(10), 1.0, 1.2))
    right = corner + np.array(proto.surface_point(1.0, 0.0, 0.0))
    w.add_panel(Panel("B", tuple(right), math.pi, math.radians(10), 1.0, 1.2))
    hw = sim_hardware(w, prehomed=True)
    hw.brush.set_duty(1.0)
    q1, q2 = w.arm.q_a
    rows: list[list[float]] = []
    arm = w.arm
    for k in range(400):          # 10 s
        t = k * 0.025
        a = math.radians(6.0) * math.sin(2 * math.pi * 0.3 * t)
        hw.servos[0].set_angle(q1 + a)
        hw.servos[1].set_angle(q2 - a - (0.25 if k >= 340 else 0.0))   # lift off at the end
        hw.slider.drive(1.0 if k < 120 else (-0.6 if k < 200 else 0.2))
        arm.servos[1].stalled = 60 <= k < 90
        arm.slider.jammed = 220 <= k < 250
        if k == 300:
            arm.slider.d -= 0.01   # a write from outside: the kernel takes it
        for _ in range(2):
            w.advance(0.0125)
            rows.append([*arm.q_a, arm.servos[0].qd, arm.servos[1].qd, arm.d_c, arm.slider.v,
                         arm.slider.i, arm.normal_force, *arm.brush_ned, *arm.contact_force_ned,
                         *arm.spring_force, arm.servos[0].load_torque,
                         arm.servos[1].load_torque, float(arm.in_contact),
                         -1.0 if arm.contact_panel is None else float(arm.contact_panel == "B"),
                         *w.vehicle.state.pos_ned, w.vehicle.aux_power_w])
    rows.append([float(len(arm.contact_path(pid)["t"])) for pid in ("A", "B")])
    for pid in ("A", "B"):
        cp = arm.contact_path(pid)
        rows.extend(np.stack([cp[k] for k in ("t", "x_s", "y_s", "force", "duty")], -1)
                    .tolist())
    return rows


def test_compiled_and_plain_arm_kernels_give_the_same_plant(monkeypatch: pytest.MonkeyPatch
                                                           ) -> None:
    """The compiled arm kernel does the plain one's floating-point operations in the same
    order: on x86-64 with numba 0.68 every sample (and every recorded contact point on both
    panels) is bit-identical; the bound, 1e-9, is for a platform whose libm rounds one
    transcendental differently in the last bit. (That the kernel is the Python it replaced
    is the reference flight's test, tests/sim_bridge/test_sim_reference.py.)"""
    pytest.importorskip("numba")
    if not vk.ENABLED:
        pytest.skip("numba disabled (PANELSWEEP_NUMBA=0)")
    plain = _segment(False, monkeypatch)
    comp = _segment(True, monkeypatch)
    # a plain arm beside a compiled vehicle (the arm switches later): reads its list copy
    assert _segment(True, monkeypatch, arm_compiled=False) == plain
    assert len(plain) == len(comp) > 801
    P, C = np.array(plain[:800]), np.array(comp[:800])
    # the segment does what it says: contact on both panels, the stop, the jam, the lift-off
    assert P[:, 7].max() > 0.5 and min(plain[800]) > 10     # both panels pressed on
    assert P[:, 4].max() - P[:, 4].min() > 0.03 and P[600, 4] < P[599, 4] - 0.009
    assert np.all(P[441:500, 5] == 0.0)          # jammed: the counterweight does not move
    assert P[-1, 19] == 0.0 and P[-1, 7] == 0.0 and P[:, 19].min() == 0.0   # lifted off
    np.testing.assert_allclose(C, P, rtol=0, atol=1e-9)
    assert comp[800] == plain[800]                # as many contact points on each panel
    np.testing.assert_allclose(np.array(comp[801:]), np.array(plain[801:]), rtol=0, atol=1e-9)


def test_the_arm_runs_the_plain_kernel_first_and_follows_its_vehicle(
        monkeypatch: pytest.MonkeyPatch) -> None:
    """A coupled arm starts on the plain kernel (its state a list), stays there while its
    vehicle does (numba absent, disabled, or a real-time run's kept kernel) and until its own
    COMPILE_AFTER_S, and switches in the step after both; an arm on its own switches after
    COMPILE_AFTER_S of its time, and stays plain without numba."""
    monkeypatch.setattr(vk, "COMPILE_AFTER_S", 0.05)
    monkeypatch.setattr(ak, "COMPILE_AFTER_S", 0.05)
    monkeypatch.setattr(ak, "_compiled", [None])        # as if numba were not installed
    monkeypatch.setattr(vk, "_compiled", [None])
    w = World(load_airframe("f550"))
    assert w.arm._core is ak.plain_core and isinstance(w.arm._a, list)
    assert len(w.arm._a) == ak.A_LEN
    w.advance(0.1)
    assert w.arm._core is ak.plain_core and not w.arm._compiled
    hw = standalone_sim_hardware("f550")
    sa = hw.holder.standalone
    sa.arm.step(0.1, 0.0025)
    assert not sa.arm._compiled
    monkeypatch.setattr(ak, "_compiled", [])
    monkeypatch.setattr(vk, "_compiled", [])
    if ak.compiled_core() is None:
        pytest.skip("numba not installed or disabled")
    w = World(load_airframe("f550"))
    w.vehicle.keep_kernel()
    w.advance(0.1)
    assert not w.vehicle._compiled and not w.arm._compiled
    w = World(load_airframe("f550"))
    w.advance(0.05)
    assert w.vehicle._compiled and not w.arm._compiled   # the vehicle steps after the arm
    w.advance(0.0025)
    assert w.arm._compiled and isinstance(w.arm._a, np.ndarray)
    monkeypatch.setattr(ak, "COMPILE_AFTER_S", 0.2)
    w = World(load_airframe("f550"))
    w.advance(0.1)
    assert w.vehicle._compiled and not w.arm._compiled   # the arm's own, later switch
    w.advance(0.11)
    assert w.arm._compiled
    monkeypatch.setattr(ak, "COMPILE_AFTER_S", 0.05)
    arm = standalone_sim_hardware("f550").holder.standalone.arm
    for k in range(1, 20):        # a clock far from zero: the plant time stepped counts
        arm.step(5000.0 + 0.0025 * k, 0.0025)
    assert not arm._compiled
    for k in range(20, 30):
        arm.step(5000.0 + 0.0025 * k, 0.0025)
    assert arm._compiled
