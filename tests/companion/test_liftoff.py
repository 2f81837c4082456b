"""The planned lift-off (companion/liftoff.py, issue 11): after the last stroke the press is
released over the time the counterweight needs, the contact-moment set-point (2c) following
the falling force, instead of stepping by ~7 cm when the brush leaves. The flight's measure
(max composite CoG shift over the lift-off) is in tests/cli/test_compensation_flight.py."""

from __future__ import annotations

import asyncio
import math

import numpy as np
import pytest

from companion.contracts import ArmContext, ContactLoad, Phase
from companion.executor import ExecutorConfig, MissionExecutor
from companion.journal import Journal
from companion.laws import make_law
from companion.liftoff import HOLD_COMPRESSION_M, release_plan
from companion.loops import ArmController
from companion.pose_correction import panel_inward_normal
from hardware.interfaces import HolderSample
from helpers.port_fakes import RecordingArm, TeleportVehicle, tilted_mission
from mission.airframe import Airframe, load_airframe
from mission.compensation import brush_normal_force, press_depth
from mission.kinematics import servo_to_link
from mission.planner import plan_mission
from sim_bridge.clock import run_lockstep
from sim_bridge.sim_hw import standalone_sim_hardware
from tests.companion.test_control import _LeaningVehicle

AF = load_airframe("f550")


def _rigid() -> Airframe:
    return AF.model_copy(update={"brush": AF.brush.model_copy(update={
        "mount_travel_m": 0.0, "mount_preload_n": 0.0, "mount_stiffness_n_m": 0.0})})


@pytest.mark.parametrize("af", [AF, _rigid()], ids=["holder", "rigid"])
def test_press_depth_inverts_the_brush_force_model(af):
    d = np.linspace(0.0, 0.15 if af.brush.compliant else 0.01, 601)
    f, _ = brush_normal_force(af, d)
    assert press_depth(af, f)[f > 0] == pytest.approx(d[f > 0], abs=1e-12)
    assert float(press_depth(af, 0.0)) == 0.0


def test_the_release_plan_holds_the_brush_on_the_holder_and_splits_the_preload():
    press = AF.brush.nominal_press_m
    p = release_plan(AF, press, 6.0)
    b = AF.brush
    f_n = float(brush_normal_force(AF, press)[0])
    assert p.force_n == pytest.approx(f_n)
    # held at HOLD_COMPRESSION_M on the holder's spring: F_h = F_0 + k_m s
    assert p.hold_force_n == pytest.approx(b.mount_preload_n
                                           + b.mount_stiffness_n_m * HOLD_COMPRESSION_M)
    # the planned force falls linearly; the depth is where the brush presses with it
    for tau in (0.0, 1.0, 2.0):
        assert p.law_force(tau) == pytest.approx(f_n * (1 - tau / 6.0))
        assert float(brush_normal_force(AF, p.depth(tau))[0]) == pytest.approx(
            max(p.law_force(tau), p.hold_force_n), rel=1e-3)
    assert p.depth(0.0) == pytest.approx(press)
    assert p.depth(5.0) == pytest.approx(p.hold_depth_m)
    # lifted when the planned force is half the held one: the preload's step split in two
    assert p.law_force(p.lift_s) == pytest.approx(0.5 * p.hold_force_n)
    # a rigid brush cannot ramp by position: it holds its press and splits its whole force
    r = release_plan(_rigid(), 0.005, 6.0)
    assert r.hold_depth_m == pytest.approx(0.005) and r.depth(3.0) == pytest.approx(0.005)
    assert r.lift_s == pytest.approx(3.0)


class _Holder:
    """A holder travel sensor reading a fixed force (N) on the f550's spring."""

    name, travel_m = "holder", AF.brush.mount_travel_m

    def __init__(self, force_n: float | None) -> None:
        self.force_n = force_n

    def read(self) -> HolderSample:
        if self.force_n is None:
            return HolderSample(0.0, 0.0, 0.0)
        s = (self.force_n - AF.brush.mount_preload_n) / AF.brush.mount_stiffness_n_m
        return HolderSample(0.0, s, self.force_n)

    def close(self) -> None:
        return None


def _release(measured: float | None) -> dict[str, object]:
    """The control loop through a lift-off after brushing at (2c)'s set-point, the holder
    reading ``measured`` N (None: no compression, the plan's force)."""
    now = [0.0]
    hw = standalone_sim_hardware(AF, clock=lambda: now[0], prehomed=True)
    hw.holder = _Holder(measured)
    arm = ArmController(AF, hw, _LeaningVehicle(None), law=make_law("static", AF))
    load = ContactLoad(float(brush_normal_force(AF, AF.brush.nominal_press_m)[0]),
                       math.radians(20))
    arm.contact_loads = {"P": load}
    arm.q_cmd = np.asarray(servo_to_link(np.radians([70.0, 75.0])), float)
    arm.set_context(ArmContext(Phase.CLEAN, "P", "1/1", True, 1))

    def tick() -> None:
        now[0] += arm.dt
        arm.tick(now[0])

    async def go() -> dict[str, object]:
        for _ in range(round(40 / arm.dt)):          # the slider at (2c)'s set-point
            tick()
        sp_contact = arm.snap.d_sp
        arm.set_context(ArmContext(Phase.RETRACT, "P", "1/1", False))
        T = arm.release_contact(0.6)
        out: dict[str, object] = {"T": T, "sp_contact": sp_contact, "lag": [], "sp": [],
                                  "ready_at": None}
        while now[0] < 40 + T + 5:
            tick()
            if out["ready_at"] is None and arm.lift_ready():
                out["ready_at"] = now[0] - 40
                out["sp_ready"] = arm.snap.d_sp
            out["lag"].append(abs(arm.snap.d_c - arm.snap.d_sp))   # type: ignore[union-attr]
            out["sp"].append(arm.snap.d_sp)                          # type: ignore[union-attr]
        out["sp_free"] = arm.static.setpoint(arm.q_cmd)
        return out

    try:
        return asyncio.run(_on_tick_clock(go, now))
    finally:
        hw.close()


async def _on_tick_clock(go, now):
    """Run ``go`` with the event loop's clock reading the ticks' time."""
    loop = asyncio.get_running_loop()
    loop.time = lambda: now[0]  # type: ignore[method-assign]
    return await go()


def test_the_loop_releases_the_contact_set_point_at_the_slider_speed():
    r = _release(None)
    T = float(r["T"])                                 # type: ignore[arg-type]
    step = abs(float(r["sp_contact"]) - float(r["sp_free"]))   # type: ignore[arg-type]
    assert step > 0.05                                # (2c) is worth ~7 cm here
    arm_speed = 0.8 * AF.slider.max_speed_m_s
    assert T == pytest.approx(step / arm_speed, rel=0.02)
    # the set-point never runs away from the slider (a step would leave it 7 cm behind)
    assert max(r["lag"]) < 0.012                      # type: ignore[type-var]
    # no sensor reading: the plan's force, lifted when it is half the held 0.6 N
    f_n = float(brush_normal_force(AF, AF.brush.nominal_press_m)[0])
    assert float(r["ready_at"]) == pytest.approx(T * (1 - 0.3 / f_n), abs=0.05)
    # and then on to the free set-point (no contact load left)
    assert float(r["sp"][-1]) == pytest.approx(float(r["sp_free"]), abs=1e-6)  # type: ignore[index]


def test_the_loop_follows_the_measured_force_and_splits_it_at_the_lift():
    """The holder says the brush presses with 0.8 N (the vehicle lagging its backing
    set-point): the law's force follows it down to there, then to half of it, the lift."""
    r = _release(0.8)
    sp_c, sp_f = float(r["sp_contact"]), float(r["sp_free"])    # type: ignore[arg-type]
    f_n = float(brush_normal_force(AF, AF.brush.nominal_press_m)[0])
    # the set-point is linear in the force: where it was when the lift was allowed
    f_ready = f_n * (float(r["sp_ready"]) - sp_f) / (sp_c - sp_f)  # type: ignore[arg-type]
    assert f_ready == pytest.approx(0.4, abs=0.01)
    assert max(r["lag"]) < 0.012                      # type: ignore[type-var]


def _fly(tmp_path, release_s: float, accuracy: float = 0.02):
    """The executor on its fakes through a one-panel, two-stroke mission, the arm telling a
    release of ``release_s`` s; returns (executor, vehicle, arm, plan)."""
    m = tilted_mission(tmp_path, width_m=0.10)
    plan = plan_mission(m)
    v = TeleportVehicle(accuracy)
    arm = RecordingArm(m.airframe, v)
    arm.release_s = release_s
    ex = MissionExecutor(plan, v, arm, Journal.open(tmp_path / "journal.json", plan, m.name,
                                                   fresh=True),
                         asyncio.Queue(), ExecutorConfig(takeoff_alt_m=3.0, press_m={
                             str(p.id): m.airframe.brush.nominal_press_m for p in plan.panels}))
    run_lockstep(asyncio.wait_for(ex.run(), 3600.0))
    return ex, v, arm, plan


def test_after_the_last_stroke_the_press_backs_out_in_step_then_the_climb(tmp_path):
    ex, v, arm, plan = _fly(tmp_path, release_s=6.0)
    pp = plan.panels[0]
    assert len(arm.releases) == 1                 # one segment: one lift-off
    _t, hold = arm.releases[0]
    press = ex.cfg.press_m[str(pp.id)]
    assert hold == pytest.approx(release_plan(AF, press, 0.0).hold_force_n)
    inward = panel_inward_normal(float(pp.segments[0].yaw_rad), pp.pose.tilt_rad)
    # the set-points sent during the lift-off: backing out along the normal, monotonically,
    # to the hold depth, then the climb
    last = arm.follows[-1].sp
    sent = [np.asarray(g.ned) for g in v.gotos]
    i0 = max(i for i, g in enumerate(sent) if np.allclose(g, last))
    backing = []
    for g in sent[i0 + 1:]:
        d = g - last
        along = float(d @ inward)
        if np.linalg.norm(d - along * inward) > 1e-9:
            break                                 # the climb: not along the normal
        backing.append(-along)
    plan_ = release_plan(AF, press, 6.0)
    assert len(backing) > 30                      # every poll_s until the arm says lift
    assert np.all(np.diff(backing) >= -1e-12) and backing[0] >= 0
    assert backing[-1] == pytest.approx(press - plan_.hold_depth_m, abs=1e-6)
    # the climb right after: the lift the arm allowed at release_s
    assert Phase.RETRACT in [c.phase for c in arm.contexts]


def test_no_release_without_a_stroke_just_brushed(tmp_path):
    """A retract that follows no stroke (the panel refused on coarse GPS) releases nothing."""
    _ex, _v, arm, _ = _fly(tmp_path, release_s=6.0, accuracy=5.0)
    assert arm.releases == []


def test_only_a_law_with_the_contact_feed_forward_gets_a_planned_lift_off():
    """(2c) is what puts the counterweight 7 cm forward for the contact; the paper's law (25)
    and ``off`` do not move it for the contact, so their brush lifts at once (no delay)."""
    from companion.laws import LAWS

    assert {n for n, c in LAWS.items() if c.contact_feed_forward} == {
        "static", "feedback", "feedback-stroke"}
    hw = standalone_sim_hardware(AF, prehomed=True)
    try:
        for name, want in (("paper", False), ("off", False), ("static", True)):
            arm = ArmController(AF, hw, _LeaningVehicle(None), law=make_law(name, AF))
            arm.contact_loads = {"P": ContactLoad(1.0, math.radians(20))}
            arm.set_context(ArmContext(Phase.RETRACT, "P", "1/1", False))

            async def go(arm: ArmController = arm) -> float:
                return arm.release_contact(0.6)
            assert (asyncio.run(go()) > 1.0) is want, name
    finally:
        hw.close()
