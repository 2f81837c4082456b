"""PX4: the pilot takes over from OFFBOARD and hands back; the mission resumes.

PX4 refuses OFFBOARD unless a set-point stream above 2 Hz is already running (COM_OF_LOSS_T),
so while paused the companion keeps a hold set-point streaming (it follows the vehicle, and PX4
ignores it in the pilot's mode); the pilot's switch back to OFFBOARD is then accepted. Without
that stream the switch is refused and the mission never resumes (the run ends at max_sim_s).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from companion.summary import read_control_csv
from helpers.flights import OnBrush, events, fly, reactions, strokes_done


def _ap_modes(tmp: Path) -> list[tuple[float, str]]:
    """(tlog time, PX4 mode) of every autopilot HEARTBEAT, in order."""
    from companion.link import read_tlog
    from companion.vehicle import decode_mode

    return [(float(getattr(m, "_timestamp", 0.0)), decode_mode("px4", m.base_mode,
                                                                m.custom_mode))
            for m in read_tlog(tmp / "f" / "flight.tlog")
            if m.get_type() == "HEARTBEAT" and m.get_srcComponent() == 1]


@pytest.fixture(scope="module")
def px4_takeover(tmp_path_factory: pytest.TempPathFactory) -> tuple[dict, OnBrush, Path]:
    """One PX4 flight for the two tests below (grouped on one xdist worker, tests/conftest.py):
    the two-stroke panel, the pilot takes over (POSCTL) 2 s into the first stroke and hands
    back (OFFBOARD) 10 s later, --auto-resume."""
    d = tmp_path_factory.mktemp("px4-takeover")
    hook = OnBrush("pilot_mode_change", "POSCTL", delay=2.0,
                   then=("pilot_mode_change", ("OFFBOARD",)), then_after=10.0)
    # two strokes: the takeover comes during the first, the resume must finish both
    s = fly(d, hook=hook, auto_resume=True, flavor="px4", max_sim_s=400.0, narrow=True)
    return s, hook, d


@pytest.mark.slow
def test_px4_flavour_flies_offboard(px4_takeover) -> None:
    """PX4 cleans a panel in OFFBOARD (the flight below: it enters OFFBOARD for the transit and
    the first stroke, before the takeover; this test flew a flight of its own, without the
    takeover, until issue 12's suite work: every assertion is the same)."""
    s, _, tmp = px4_takeover
    assert s["flavor"] == "px4"
    assert s["panels"][0]["status"] == "cleaned"
    modes = {m for _, m in _ap_modes(tmp)}
    assert "OFFBOARD" in modes
    # OFFBOARD before the pilot's switch, not only after the hand-back
    seq = [m for _, m in _ap_modes(tmp)]
    assert "OFFBOARD" in seq[:seq.index("POSCTL")]


@pytest.mark.slow
def test_px4_pilot_takeover_stops_arm_in_one_period_and_auto_resumes(px4_takeover) -> None:
    s, hook, tmp_path = px4_takeover
    assert hook.t is not None and hook.t_then is not None
    r = [x for x in reactions(tmp_path) if x["fault"] == "pilot_takeover"]
    assert r and r[0]["action"] == "stow_wait"
    log = read_control_csv(tmp_path / "f" / "control.csv")
    lost = np.flatnonzero(log["ctl"] == 0)
    lost = lost[log["t"][lost] > hook.t]
    k = int(lost[0])
    # within one control period of seeing the switch: brush off, stroke no longer followed
    assert log["brush"][k] == 0.0 and log["brush"][k - 1] == 1.0
    assert log["phase"][k - 1] == "clean"
    assert log["t"][k] - hook.t <= 1.1
    # the pilot's switch back was accepted: OFFBOARD again after POSCTL, and the companion
    # had control (ctl = 1) again after the hand-back
    modes = [m for _, m in _ap_modes(tmp_path)]
    i_pos = modes.index("POSCTL")
    assert "OFFBOARD" in modes[i_pos:]
    back = np.flatnonzero((log["ctl"] == 1) & (log["t"] > hook.t_then))
    assert back.size and log["t"][back[0]] - hook.t_then <= 1.5
    # PX4 said nothing about offboard being unavailable (the stream was live)
    from companion.link import read_tlog

    texts = [m.text for m in read_tlog(tmp_path / "f" / "flight.tlog")
             if m.get_type() == "STATUSTEXT" and m.get_srcComponent() == 1]
    assert not [t for t in texts if "Offboard is currently not available" in t]
    # resumed and finished the panel, nothing done twice
    assert s["panels"][0]["status"] == "cleaned" and s["completed"]
    done = strokes_done(tmp_path)
    assert len(done) == len(set(done)) == s["panels"][0]["strokes_planned"]
    starts = [e for e in events(tmp_path) if e["kind"] == "stroke_start"
              and e["t"] > hook.t_then]
    assert starts


# ---- the facade against the simulator (lockstep) ------------------------------------------
def _facade():
    from helpers.facade import Flight, lockstep
    return Flight, lockstep


async def _takeover_mid_move(f, ap, pilot_mode: str) -> np.ndarray:
    """Fly towards a target 6 m north, hand the vehicle to the pilot half-way; returns the
    position the vehicle holds in the pilot's mode (m, NED)."""
    import asyncio

    events = ap.subscribe_state()
    ap.set_position_target(ap.position_ned() + np.array([6.0, 0.0, 0.0]), 0.0)
    await asyncio.sleep(1.5)
    f.sim.world.faults.pilot_mode_change(pilot_mode)
    ev = await events.get(2.0)
    assert not ev.in_control and not ev.requested
    events.close()
    await asyncio.sleep(3.0)  # braked and holding
    return np.asarray(f.truth.pos_ned, float).copy()


def test_px4_switch_back_to_offboard_needs_the_kept_stream_and_holds_where_the_pilot_left():
    import asyncio

    Flight, lockstep = _facade()

    @lockstep
    async def body():
        async with Flight("px4") as f:
            ap = await f.fly_to_hover()
            held = await _takeover_mid_move(f, ap, "POSCTL")
            assert np.linalg.norm(held[:2] - ap.target[0][:2]) > 1.0  # short of the target
            # without the stream PX4 refuses the pilot's switch back
            n = ap.setpoints_sent
            f.sim.world.faults.pilot_mode_change("OFFBOARD")
            await asyncio.sleep(1.5)
            assert ap.mode == "POSCTL" and ap.setpoints_sent == n
            assert any("Offboard is currently not available" in s.text
                       for s in ap.statustexts)
            # kept available: a hold set-point at the vehicle's position streams at 20 Hz
            ap.keep_control_available(True)
            await asyncio.sleep(2.0)
            assert (ap.setpoints_sent - n) / 2.0 == pytest.approx(20.0, abs=1.5)
            assert np.linalg.norm(ap.target[0] - held) < 0.15
            events = ap.subscribe_state()
            f.sim.world.faults.pilot_mode_change("OFFBOARD")
            ev = await events.get(2.0)
            assert ev.mode == "OFFBOARD" and ev.in_control and not ev.requested
            ap.keep_control_available(False)
            await asyncio.sleep(4.0)
            # holds where the pilot left it, not on to the target from before the takeover
            assert np.linalg.norm(np.asarray(f.truth.pos_ned) - held) < 0.3
            assert ap.in_control
    body()


def test_arducopter_keep_control_available_sends_nothing():
    import asyncio

    Flight, lockstep = _facade()

    @lockstep
    async def body():
        async with Flight("arducopter") as f:
            ap = await f.fly_to_hover()
            await _takeover_mid_move(f, ap, "LOITER")
            ap.keep_control_available(True)
            n = ap.setpoints_sent
            await asyncio.sleep(1.5)
            assert ap.setpoints_sent == n  # GUIDED needs no stream: nothing fights LOITER
    body()


@pytest.mark.parametrize("flavor", ["arducopter", "px4"])
def test_take_control_after_a_takeover_holds_here_not_the_old_target(flavor):
    import asyncio

    Flight, lockstep = _facade()

    @lockstep
    async def body():
        async with Flight(flavor) as f:
            ap = await f.fly_to_hover()
            held = await _takeover_mid_move(f, ap, "LOITER" if flavor == "arducopter"
                                            else "POSCTL")
            await ap.take_control()
            assert ap.in_control
            assert np.linalg.norm(ap.target[0] - held) < 0.15
            await asyncio.sleep(4.0)
            assert np.linalg.norm(np.asarray(f.truth.pos_ned) - held) < 0.3
    body()
