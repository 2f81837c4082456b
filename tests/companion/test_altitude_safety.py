"""Issue 15: the mission's altitude datum, the altitude check before arming and the run-time
set-point floor (the companion once sent SET_POSITION_TARGET_LOCAL_NED z = +564 m)."""

from __future__ import annotations

import asyncio
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
from pymavlink import mavutil

from companion.altitude import (
    AltitudeRefused,
    SetpointFloor,
    brush_reach_m,
    check_altitudes,
)
from companion.cli import main
from companion.link import MavLink
from companion.telemetry import GroundStation
from companion.vehicle import Autopilot
from helpers.flights import fly
from mission.errors import MissionError
from mission.loader import load_mission
from sim_bridge.clock import run_lockstep
from sim_bridge.server import start_sim
from sim_bridge.world import World

ROOT = Path(__file__).resolve().parents[2]
ROOFTOP = ROOT / "examples" / "rooftop-3.yaml"

HEAD = "name: t\n{ref}origin: {{lat: 24.45, lon: 54.37{alt}}}\n"
PANELS = """\
cleaning:
  transit_alt_m: 8
panels:
  - id: A
    corner: {east_m: 1.0, north_m: 2.0, up_m: 0.3}
    azimuth_deg: 180
    tilt_deg: 20
    width_m: 0.65
    length_m: 0.42
"""


def _mission(tmp_path: Path, ref: str | None, alt: float | None) -> Path:
    text = HEAD.format(ref="" if ref is None else f"altitude_ref: {ref}\n",
                       alt="" if alt is None else f", alt_m: {alt}") + PANELS
    p = tmp_path / "m.yaml"
    p.write_text(text)
    return p


def _problem(path: Path) -> str:
    with pytest.raises(MissionError) as ei:
        load_mission(path)
    assert len(ei.value.problems) == 1
    return str(ei.value.problems[0])


# ---- the datum in the mission file --------------------------------------------------------------
def test_home_is_the_default_datum_and_origin_alt_defaults_to_the_take_off_height(tmp_path):
    m = load_mission(_mission(tmp_path, None, None))
    assert m.altitude_ref == "home" and m.origin[2] == 0.0
    m = load_mission(_mission(tmp_path, "home", 2.5))
    assert m.altitude_ref == "home" and m.origin[2] == 2.5
    assert load_mission(ROOFTOP).altitude_ref == "amsl"


def test_ellipsoid_is_refused_for_want_of_a_geoid_model(tmp_path):
    p = _mission(tmp_path, "ellipsoid", 40.0)
    line = _problem(p)
    assert line.startswith(f"{p}:2: altitude_ref = 'ellipsoid': no geoid model")
    assert "amsl" in line and "home" in line


def test_an_origin_altitude_without_its_datum_is_refused(tmp_path):
    p = _mission(tmp_path, None, 12.0)
    line = _problem(p)
    assert line.startswith(f"{p}:2: altitude_ref = None: missing: origin.alt_m = 12 needs")


def test_amsl_needs_the_origin_altitude_and_unknown_names_are_refused(tmp_path):
    assert "origin.alt_m = None: missing: altitude_ref amsl" in _problem(
        _mission(tmp_path, "amsl", None))
    line = _problem(_mission(tmp_path, "agl", 1.0))
    assert "altitude_ref = 'agl'" in line and "home" in line


def test_the_plan_command_refuses_ellipsoid_with_one_line_and_exit_2(tmp_path, capsys):
    p = _mission(tmp_path, "ellipsoid", 40.0)
    assert main(["plan", str(p)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "altitude_ref = 'ellipsoid'" in err[0]


# ---- the check before arming ---------------------------------------------------------------------
def _home(alt: float, z: float = 0.0) -> SimpleNamespace:
    return SimpleNamespace(lat_deg=24.4539, lon_deg=54.3773, alt_amsl_m=alt,
                           pos_ned=np.array([0.0, 0.0, z]))


def test_rooftop_3_against_a_home_at_584_m_is_refused_with_both_altitudes_and_datums():
    m = load_mission(ROOFTOP)
    with pytest.raises(AltitudeRefused) as ei:
        check_altitudes(m, _home(584.0), _home(584.0))
    msg = str(ei.value)
    assert "\n" not in msg
    assert "at 12.30 m AMSL (mission, altitude_ref amsl)" in msg
    assert "571.70 m below the autopilot's home 584.00 m AMSL (HOME_POSITION" in msg
    assert "refused before arming" in msg


def test_rooftop_3_against_its_own_home_passes_and_sets_the_floor():
    m = load_mission(ROOFTOP)
    chk = check_altitudes(m, _home(12.0), _home(12.0))
    assert chk.lowest_amsl_m == pytest.approx(12.3, abs=1e-3)
    assert chk.highest_amsl_m == pytest.approx(20.0, abs=1e-3)   # transit 8 m above origin
    # the floor: the lower of home (z 0) and the lowest panel point (z -0.3) minus the reach,
    # minus the margin; the issue's +564.09 m is far below it
    reach = brush_reach_m(m.airframe)
    assert 0.3 < reach < 1.0
    assert chk.floor_z_ned == pytest.approx(max(0.0, -0.3 + reach) + 1.0, abs=0.01)
    assert not SetpointFloor(chk.floor_z_ned).allows([0.0, 0.0, 564.09])


def test_too_high_above_home_is_refused_and_home_datum_follows_home(tmp_path):
    m = load_mission(_mission(tmp_path, "home", 0.0))
    # heights above home: the same mission passes wherever home is
    for alt in (-20.0, 12.0, 584.0):
        chk = check_altitudes(m, _home(alt))
        assert chk.lowest_amsl_m == pytest.approx(alt + 0.3, abs=1e-3)
    high = load_mission(_mission(tmp_path, "amsl", 100.0))
    with pytest.raises(AltitudeRefused, match=r"the transit height at 108.00 m AMSL .* "
                                              r"96.00 m above the autopilot's home 12.00"):
        check_altitudes(high, _home(12.0))


# ---- the whole command: refused before arming, nothing flies ----------------------------------
def _tlog(path: Path) -> list:
    log = mavutil.mavlink_connection(str(path), dialect="ardupilotmega")
    out = []
    while (m := log.recv_match()) is not None:
        out.append(m)
    return out


def test_fly_sim_with_home_at_584_m_refuses_rooftop_3_before_arming(tmp_path, capsys):
    rc = main(["fly", "--sim", str(ROOFTOP), "--sim-home-alt", "584", "--quiet",
               "--flight-dir", str(tmp_path / "f")])
    assert rc == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1
    assert "12.30 m AMSL (mission, altitude_ref amsl)" in err[0]
    assert "home 584.00 m AMSL (HOME_POSITION; EKF origin 584.00 m AMSL" in err[0]
    msgs = _tlog(tmp_path / "f" / "flight.tlog")
    assert any(m.get_type() == "HOME_POSITION" for m in msgs)   # it did talk to the autopilot
    sent = [m for m in msgs if m.get_srcComponent() == 191]
    assert not [m for m in sent if m.get_type().startswith("SET_POSITION_TARGET")]
    assert not [m for m in sent if m.get_type() == "COMMAND_LONG" and m.command in (
        mavutil.mavlink.MAV_CMD_COMPONENT_ARM_DISARM, mavutil.mavlink.MAV_CMD_NAV_TAKEOFF)]
    assert not (tmp_path / "f" / "summary.json").exists()


@pytest.mark.slow
def test_a_home_relative_mission_flies_from_a_home_at_584_m(tmp_path):
    # tiny (test_fly_sim) gives its heights above the take-off point: a home anywhere is right
    s = fly(tmp_path, sim_home_alt_m=584.0, narrow=True)    # two strokes: it cleans
    assert s["panels_cleaned"] == 1
    assert s["faults"].get("setpoint_floor", 0) == 0


# ---- the run-time floor at the set-point facade ---------------------------------------------
def test_the_564_m_set_point_is_never_sent(tmp_path):
    """The facade with the floor the checks set: z = +564.09 is refused, never on the wire;
    the vehicle holds, a STATUSTEXT says why, the violation is reported."""
    tlog = tmp_path / "flight.tlog"
    seen: list[str] = []

    async def run():
        world = World(seed=1)
        async with start_sim("arducopter", ["udpin:127.0.0.1:0"], world=world) as sim:
            link = await MavLink.connect(f"udpout://127.0.0.1:{sim.address(0)[1]}",
                                         tlog=tlog, wait_heartbeat_s=5.0)
            ground = GroundStation(link)   # STATUSTEXT out, wired as `panelsweep fly` does
            ground.start()
            ap = Autopilot(link, notify=ground.statustext)
            try:
                await ap.start(5.0)
                await ap.wait_ready(60.0)
                await ap.takeoff(3.0, timeout=60)
                ap.floor = SetpointFloor(1.5, "test", seen.append)
                here = ap.position_ned()
                ap.set_position_target([here[0], here[1], 564.09], 0.0)
                target = ap._target
                await asyncio.sleep(3.0)
                return here, target, ap.position_ned(), ap.statustexts
            finally:
                await ap.close()
                await ground.close()
                await link.close()
    here, target, after, _ = run_lockstep(run())
    assert len(seen) == 1 and "+564.09 m below the floor z +1.50 m" in seen[0]
    np.testing.assert_allclose(target[0], here, atol=0.05)          # held where it was
    assert after[2] < 0.0 and abs(after[2] - here[2]) < 0.3            # and did not sink
    msgs = _tlog(tlog)
    out = [m for m in msgs if m.get_srcComponent() == 191]
    targets = [m for m in out if m.get_type() == "SET_POSITION_TARGET_LOCAL_NED"]
    assert targets and max(m.z for m in targets) <= 1.5
    assert any(m.get_type() == "STATUSTEXT" and "below floor" in m.text for m in out)


def test_a_mapping_that_puts_the_mission_564_m_down_is_caught_at_run_time(tmp_path,
                                                                         monkeypatch):
    """The issue's flight with the check before arming passed (the datum bug hides in the
    frame mapping instead): every set-point the mapping makes is 564 m down. None is sent; the
    executor stows and aborts the panel; the vehicle comes home."""
    from companion import service

    real = service.AutopilotVehicle.to_local

    def sunk(self, mission_ned):
        return real(self, mission_ned) + np.array([0.0, 0.0, 564.09])
    monkeypatch.setattr(service.AutopilotVehicle, "to_local", sunk)
    s = fly(tmp_path)
    assert s["panels_cleaned"] == 0
    assert s["faults"].get("setpoint_floor", 0) >= 1
    assert s["panels"][0]["status"] == "aborted"
    msgs = _tlog(tmp_path / "f" / "flight.tlog")
    targets = [m for m in msgs if m.get_srcComponent() == 191
               and m.get_type() == "SET_POSITION_TARGET_LOCAL_NED"]
    assert targets and max(m.z for m in targets) < 3.0
    assert any(m.get_type() == "STATUSTEXT" and "below floor" in m.text for m in msgs)
