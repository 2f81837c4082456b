"""The vehicle's per-step kernel (``sim_bridge.vehicle_kernel``): the numba-compiled path and the
plain-Python path compute the same flight, and the plain path is what runs without numba."""

from __future__ import annotations

import math

import numpy as np
import pytest

from mission.airframe import load_airframe
from sim_bridge import vehicle_kernel as vk
from sim_bridge.clock import run_lockstep, run_realtime
from sim_bridge.contracts import PositionTarget
from sim_bridge.sim_hw import sim_hardware
from sim_bridge.world import Panel, World


def _segment(compiled: bool, monkeypatch: pytest.MonkeyPatch) -> list[list[float]]:
    """Take-off, a climb to 2 m, then the brush pressed on a panel with the arm swinging and
    the slider driven: every branch of the kernel (ground idle, lift-off, the integrators, the
    mixer, the external force, the re-orthonormalisation) runs. The truth every 10 steps."""
    monkeypatch.setattr(vk, "ENABLED", compiled)
    monkeypatch.setattr(vk, "COMPILE_AFTER_S", 0.0)   # from the first step
    w = World(load_airframe("f550"), gps_error_m=0.02, turbulence_m_s=0.3, seed=3)
    w.advance(w.sensors.ekf_delay_s)
    assert w.vehicle._compiled is compiled
    w.vehicle.set_armed(True)
    w.vehicle.set_target(PositionTarget(pos_ned=np.array([0.0, 0.0, -2.0])))
    rows: list[list[float]] = []

    def sample() -> None:
        st = w.vehicle.state
        rows.append([*st.pos_ned, *st.vel_ned, *st.rpy, *st.omega_body, *st.motors,
                     st.battery_v, w.arm.normal_force, float(st.landed)])

    for _ in range(240):          # 6 s: off the ground and settling at 2 m
        w.advance(0.025)
        sample()
    b = np.array(w.arm.brush_ned)
    proto = Panel("P", (0.0, 0.0, 0.0), math.pi, math.radians(10), 1.0, 1.2)
    corner = b - proto.surface_point(0.5, 0.3, -0.005)
    w.add_panel(Panel("P", tuple(corner), math.pi, math.radians(10), 1.0, 1.2))
    hw = sim_hardware(w, prehomed=True)
    hw.brush.set_duty(1.0)
    hw.slider.drive(0.4)
    q1, q2 = w.arm.q_a
    for k in range(120):          # 3 s in contact
        a = math.radians(4.0) * math.sin(2 * math.pi * 0.5 * k / 40)
        hw.servos[0].set_angle(q1 + a)
        hw.servos[1].set_angle(q2 - a)
        w.advance(0.025)
        sample()
    assert w.arm.in_contact or w.arm.normal_force >= 0.0
    return rows


def test_compiled_and_plain_kernels_fly_the_same_bits(monkeypatch: pytest.MonkeyPatch) -> None:
    """The compiled kernel does the plain one's floating-point operations in the same order
    (no fastmath, the same libm calls): on x86-64 with numba 0.68 every sample of 9 s of
    flight is bit-identical. What could differ is numba's semantics of the same source (float
    ``%``, ``**``, ``min`` over a list, int/float typing), which would show as mm to m within a
    step; the bound, 1e-9 (m, m/s, rad, rad/s, N, V), lets a platform whose libm rounds one
    transcendental differently in the last bit pass. (That the kernel is the Python it
    replaced is the reference flight's test: tests/sim_bridge/test_sim_reference.py.)"""
    pytest.importorskip("numba")
    if not vk.ENABLED:
        pytest.skip("numba disabled (PANELSWEEP_NUMBA=0)")
    plain = np.array(_segment(False, monkeypatch))
    comp = np.array(_segment(True, monkeypatch))
    assert plain.shape == comp.shape == (360, 21)
    assert plain[0, 2] == 0.0 or plain[0, 2] > -0.01       # starts on the ground
    assert plain[239, 2] == pytest.approx(-2.0, abs=0.1)   # and climbs to 2 m
    assert plain[-1, 19] > 0.0                              # the brush presses on the panel
    np.testing.assert_allclose(comp, plain, rtol=0, atol=1e-9)


def test_the_plain_kernel_runs_first_and_without_numba(monkeypatch: pytest.MonkeyPatch
                                                       ) -> None:
    """A vehicle starts on the plain kernel (its arrays are Python lists, numba is not
    imported for a short run); with numba absent (``compiled_core()`` None) or disabled it
    stays there past ``COMPILE_AFTER_S`` and keeps flying."""
    monkeypatch.setattr(vk, "COMPILE_AFTER_S", 0.05)
    monkeypatch.setattr(vk, "_compiled", [None])        # as if numba were not installed
    w = World(load_airframe("f550"))
    assert w.vehicle._core is vk.plain_core
    assert isinstance(w.vehicle._x, list) and len(w.vehicle._x) == vk.X_LEN
    w.advance(0.1)
    assert w.vehicle._core is vk.plain_core and not w.vehicle._compiled
    assert w.vehicle.state.landed
    monkeypatch.setattr(vk, "ENABLED", False)
    w = World(load_airframe("f550"))
    w.advance(0.1)
    assert w.vehicle._core is vk.plain_core


def test_a_real_time_run_never_switches_kernels_mid_run(monkeypatch: pytest.MonkeyPatch) -> None:
    """On a real-time loop the world keeps the kernel it started with (loading the compiled one
    would pause the loop and drop steps); in lockstep it switches after COMPILE_AFTER_S."""
    pytest.importorskip("numba")
    if not vk.ENABLED:
        pytest.skip("numba disabled (PANELSWEEP_NUMBA=0)")
    monkeypatch.setattr(vk, "COMPILE_AFTER_S", 0.05)
    vk.compiled_core()   # loaded before the run (its cost is not the test's subject)

    async def fly(w: World, seconds: float) -> None:
        import asyncio

        task = asyncio.create_task(w.run())
        await asyncio.sleep(seconds)
        task.cancel()

    w = World(load_airframe("f550"))
    run_realtime(fly(w, 0.3), speedup=2.0)
    assert w.t > 0.1 and not w.vehicle._compiled
    w = World(load_airframe("f550"))
    run_lockstep(fly(w, 0.3))
    assert w.t > 0.1 and w.vehicle._compiled
