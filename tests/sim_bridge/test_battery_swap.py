"""Battery swap between sorties: the simulator's public pack change (a full pack and the autopilot
power-cycled), MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN, and the companion's swap in `panelsweep fly`.

Everything runs on the lockstep virtual-time loop against the real pymavlink client of
test_sim_pymavlink (or the companion's own link), so the reboot's seconds of silence cost
milliseconds.
"""

from __future__ import annotations

import asyncio

import pytest
from pymavlink.dialects.v20 import ardupilotmega as M

from helpers.flights import OnBrush, events, fly, strokes_done
from helpers.sim import airborne, hb_where, run, session, wait_ekf
from sim_bridge.server import start_sim
from sim_bridge.world import World


async def _latch_battery_failsafe(sim, cl) -> None:
    """Drain the pack under BATT_LOW_VOLT on the ground until the failsafe latches (10 s)."""
    await cl.interval(M.MAVLINK_MSG_ID_BATTERY_STATUS, 2)
    sim.world.faults.low_battery(0.05)
    txt = await cl.recv("STATUSTEXT", 13, lambda m: m.text.startswith("Battery 1 is low"))
    assert txt is not None
    assert "battery" in sim.autopilot.failsafe


# ---- the world: only the pack ----------------------------------------------------------------
def test_world_swap_battery_fills_the_pack_and_refuses_armed_or_in_the_air():
    w = World(seed=1)
    w.vehicle.battery.set_soc(0.1)
    w.vehicle.set_armed(True)
    with pytest.raises(RuntimeError, match="armed"):
        w.swap_battery()
    assert w.vehicle.battery.soc == pytest.approx(0.1)
    w.vehicle.set_armed(False)
    w.swap_battery()
    assert w.vehicle.battery.soc == 1.0
    with pytest.raises(ValueError, match="soc"):
        w.swap_battery(1.5)


# ---- the simulated autopilot: pack change = power cycle --------------------------------------
def test_swap_clears_latched_failsafe_and_charge_restarts_ekf_and_forgets_streams():
    async def main():
        async with session() as (sim, cl):
            ap = sim.autopilot
            loop = asyncio.get_running_loop()
            await wait_ekf(cl)
            await _latch_battery_failsafe(sim, cl)
            assert ap._prearm_failures()   # latched: no arming on this pack
            assert not (await cl.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1)).result == \
                M.MAV_RESULT_ACCEPTED
            consumed = ap._msg_battery_status().current_consumed
            assert consumed > 0
            boot_before = ap.time_boot_s
            assert boot_before > 12
            t0 = loop.time()
            ap.swap_battery()
            assert ap.rebooting and ap.failsafe == set()
            assert sim.world.vehicle.battery.soc == 1.0
            # silent for REBOOT_S: not one message (heartbeats included) gets out
            n0 = len(cl.log)
            await asyncio.sleep(ap.REBOOT_S - 0.2)
            cl.pump()
            assert len(cl.log) == n0
            hb = await hb_where(cl, lambda m: True, 2.0)
            assert hb is not None and hb.system_status == M.MAV_STATE_STANDBY
            assert hb.custom_mode == 0   # boot mode STABILIZE, disarmed
            assert not hb.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED
            # the boot clock restarted, the battery stream was forgotten with the reboot
            assert ap.time_boot_s < ap.REBOOT_S + 1.5
            t_back = loop.time()
            await asyncio.sleep(1.0)
            assert cl.count("BATTERY_STATUS", t_back, loop.time()) == 0
            await cl.interval(M.MAVLINK_MSG_ID_BATTERY_STATUS, 2)
            bs = await cl.recv("BATTERY_STATUS", 2)
            assert bs.current_consumed < 5   # mAh since the boot, not the old pack's
            assert bs.charge_state == M.MAV_BATTERY_CHARGE_STATE_OK
            # the EKF starts over: no position (so no GUIDED, no home) until ekf_delay_s
            assert not ap._ekf_ok() and ap.home_ned is None
            ack = await cl.mode(4)
            assert ack.result != M.MAV_RESULT_ACCEPTED and ap.mode == "STABILIZE"
            await wait_ekf(cl, timeout=sim.world.sensors.ekf_delay_s + 2)
            assert loop.time() - t0 >= ap.REBOOT_S + sim.world.sensors.ekf_delay_s - 0.05
            assert ap.home_ned is not None
            # the new pack flies: GUIDED, arm, take off
            await airborne(cl, 2.0)
    run(main())


def test_swap_and_reboot_refused_armed_or_in_the_air_and_nothing_changes():
    async def main():
        async with session() as (sim, cl):
            ap = sim.autopilot
            await wait_ekf(cl)
            assert (await cl.mode(4)).result == M.MAV_RESULT_ACCEPTED
            assert (await cl.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1)).result == \
                M.MAV_RESULT_ACCEPTED
            sim.world.vehicle.battery.set_soc(0.3)
            # armed on the ground
            with pytest.raises(RuntimeError, match="armed"):
                ap.swap_battery()
            ack = await cl.command(M.MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN, 1)
            assert ack.result == M.MAV_RESULT_FAILED   # ArduPilot: refused when armed
            assert not ap.rebooting and ap.armed and sim.world.vehicle.battery.soc < 0.31
            # flying
            ack = await cl.command(M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 3.0)
            assert ack.result == M.MAV_RESULT_ACCEPTED
            await asyncio.sleep(4.0)
            assert not ap.landed
            with pytest.raises(RuntimeError, match="armed"):
                ap.swap_battery()
            ap.armed = False   # even a (hypothetically) disarmed vehicle in the air: refused
            with pytest.raises(RuntimeError, match="in the air"):
                ap.reboot()
            ap.armed = True
            assert not ap.rebooting and ap.mode == "GUIDED"
            assert (await cl.command(M.MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN, 2)).result == \
                M.MAV_RESULT_UNSUPPORTED   # shutdown: not simulated
    run(main())


def test_reboot_command_on_the_ground_acks_then_goes_silent_then_streams_nothing_unasked():
    async def main():
        async with session() as (sim, cl):
            ap = sim.autopilot
            loop = asyncio.get_running_loop()
            await wait_ekf(cl)
            await cl.interval(M.MAVLINK_MSG_ID_ATTITUDE, 10)
            ack = await cl.command(M.MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN, 1)
            assert ack.result == M.MAV_RESULT_ACCEPTED   # the ACK before the reboot
            t0 = loop.time()
            assert ap.rebooting
            hb = await hb_where(cl, lambda m: True, ap.REBOOT_S + 1.5)
            assert hb is not None
            t_hb = next(t for t, m in reversed(cl.log) if m is hb)
            assert t_hb - t0 >= ap.REBOOT_S - 0.01
            # every link's intervals are gone: no ATTITUDE until asked again
            await asyncio.sleep(1.0)
            assert cl.count("ATTITUDE", t_hb, loop.time()) == 0
            await cl.interval(M.MAVLINK_MSG_ID_ATTITUDE, 10)
            assert await cl.recv("ATTITUDE", 1.0) is not None
    run(main())


def test_px4_reboot_refused_when_armed_is_denied():
    async def main():
        async with session("px4") as (sim, cl):
            await asyncio.sleep(5.0)   # PX4 sends no EKF_STATUS_REPORT: wait it out
            assert (await cl.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1)).result == \
                M.MAV_RESULT_ACCEPTED
            ack = await cl.command(M.MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN, 1)
            assert ack.result == M.MAV_RESULT_DENIED and not sim.autopilot.rebooting
    run(main())


# ---- the companion's swap between sorties (panelsweep fly --sim) ------------------------------
@pytest.mark.slow
def test_second_sortie_after_swap_resumes_from_the_journal(tmp_path):
    # low battery on the 2nd stroke: finish it, RTL, land; the pack is swapped, the autopilot
    # rebooted through MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN; the second sortie must arm (it could
    # not with the battery failsafe latched) and clean the strokes not yet done, none twice
    # a three-stroke panel (0.20 m; it was the five-stroke one): a stroke before the low
    # battery's, its own, and one left for the second sortie
    hook = OnBrush("low_battery", 0.15, delay=2.0, nth_brush=2)
    s = fly(tmp_path, panels=1, widths=(0.20,), hook=hook, sorties=2)
    ev = events(tmp_path)
    kinds = [e["kind"] for e in ev]
    assert kinds.count("sortie_end") == 1 and kinds.count("sortie_start") == 1
    i_end, i_start = kinds.index("sortie_end"), kinds.index("sortie_start")
    done = strokes_done(tmp_path)
    before = [e["key"] for e in ev[:i_end] if e["kind"] == "stroke_done"]
    after = [e["key"] for e in ev[i_start:] if e["kind"] == "stroke_done"]
    assert before and after, (before, after)
    assert len(done) == len(set(done)) == s["panels"][0]["strokes_planned"]
    assert set(before).isdisjoint(after)
    # the reboot took its time: silence, then the EKF initialising, before sortie 2 started
    gap = ev[i_start]["t"] - ev[i_end]["t"]
    assert gap >= 4.0 + 3.0 - 0.1
    assert s["completed"] is True and s["panels"][0]["status"] == "cleaned"


# ---- the companion's side: reboot over its own link and wait for the new boot ----------------
def test_companion_reboot_waits_for_fresh_ekf_home_and_battery_and_refusal_is_an_error(tmp_path):
    from companion.cli.fly import _connect, reboot_autopilot
    from mission.errors import PanelsweepError

    async def main():
        world = World(seed=2)
        async with start_sim("arducopter", ["udpin:127.0.0.1:0"], world=world) as sim:
            port = sim.address()[1]
            link, ap, ground = await _connect(f"udpout://127.0.0.1:{port}", tmp_path,
                                              "arducopter")
            try:
                await ap.wait_ready(20.0)
                loop = asyncio.get_running_loop()
                # armed: refused, and said so
                await ap.set_mode("GUIDED")
                await ap.arm()
                with pytest.raises(PanelsweepError, match="refused"):
                    await reboot_autopilot(ap)
                assert not sim.autopilot.rebooting
                await ap.disarm()
                rounds = ap.interval_rounds
                t0 = loop.time()
                t_boot = await reboot_autopilot(ap)
                # back only after the silence; ready only after the EKF's delay from the boot
                assert t_boot - t0 >= sim.autopilot.REBOOT_S - 0.05
                assert loop.time() - t0 >= sim.autopilot.REBOOT_S + world.sensors.ekf_delay_s
                assert ap.interval_rounds > rounds   # the intervals were asked for again
                tm = ap.telemetry
                for name in ("battery", "gps", "home", "ekf"):
                    assert getattr(tm, name).t >= t_boot, name
                assert tm.ekf.pos_horiz_abs
                assert sim.autopilot.time_boot_s < loop.time() - t0 + 0.1
                # and the vehicle flies again
                await ap.set_mode("GUIDED")
                await ap.arm()
                assert ap.armed
            finally:
                await ap.close()
                await ground.close()
                await link.close()
    run(main())
