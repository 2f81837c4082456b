"""Optional: the example flight against a real PX4 SITL (SIH, no Gazebo), when one is given.

Set ``PANELSWEEP_PX4_SITL`` to a PX4 ``px4`` SITL binary (``make px4_sitl_default`` in a PX4
tree, built outside this repo: DEVELOPERS.md); its ``etc`` directory is taken from beside
``bin`` (``build/px4_sitl_default/etc``). Without it every test here is skipped, saying so; CI
has none. Nothing is downloaded.

Each test starts PX4 with the SIH hexa-X (``PX4_SIM_MODEL=sihsim_hex``) in a fresh network
namespace (``unshare -n``: PX4 opens UDP ports on every interface), in a working directory of its
own, and runs ``panelsweep fly MISSION --connect udpin://0.0.0.0:14540 --hardware sim`` there:
14540 is where PX4's onboard (offboard API) MAVLink instance sends. SIH's home is its default
(SIH_LOC_LAT0/LON0, Zurich), so the mission's origin is put there, heights relative to home.
"""

from __future__ import annotations

import math
import os
import shlex
import subprocess
from pathlib import Path

import pytest

from helpers.flights import PANEL, TINY
from helpers.netns import fly_beside_autopilot

PX4 = os.environ.get("PANELSWEEP_PX4_SITL", "")
FLIGHT_TIMEOUT_S = float(os.environ.get("PANELSWEEP_PX4_TIMEOUT_S", "600"))
SIH_HOME = (47.397742, 8.545594)      # SIH_LOC_LAT0 / SIH_LOC_LON0 defaults (sih_params.c)
MISSION = (TINY.replace("name: tiny", "name: px4sih")
           .replace("origin: {lat: 24.4539, lon: 54.3773}",
                    f"origin: {{lat: {SIH_HOME[0]}, lon: {SIH_HOME[1]}}}")
           + PANEL.format(pid="S1", east=1.0, w=0.10, length=0.15))


def _why_not() -> str | None:
    if not PX4:
        return ("no PX4 SITL: set PANELSWEEP_PX4_SITL=/path/to/build/px4_sitl_default/bin/px4 to "
                "fly against it; DEVELOPERS.md says how to build one")
    if not (os.path.isfile(PX4) and os.access(PX4, os.X_OK)):
        return f"PANELSWEEP_PX4_SITL={PX4}: not an executable file"
    if not (Path(PX4).resolve().parents[1] / "etc" / "init.d-posix" / "rcS").is_file():
        return f"PANELSWEEP_PX4_SITL={PX4}: no etc/init.d-posix/rcS beside its bin directory"
    if subprocess.run(["unshare", "-n", "true"], capture_output=True).returncode != 0:
        return "cannot make a network namespace (unshare -n): PX4 would listen on every interface"
    return None


_WHY_NOT = _why_not()
pytestmark = pytest.mark.skipif(_WHY_NOT is not None, reason=_WHY_NOT or "")


def _fly(tmp_path: Path) -> dict:
    mission = tmp_path / "px4.yaml"
    mission.write_text(MISSION)
    assert f"lat: {SIH_HOME[0]}" in MISSION
    etc = Path(PX4).resolve().parents[1] / "etc"
    return fly_beside_autopilot(
        tmp_path, mission, "udpin://0.0.0.0:14540",
        "PX4_SIM_MODEL=sihsim_hex PX4_SIMULATOR=sihsim " + shlex.join([PX4, "-d", str(etc)]),
        FLIGHT_TIMEOUT_S, cwd=tmp_path / "rootfs")


def test_stock_sih_gps_is_refused_by_its_h_acc_not_its_hdop(tmp_path: Path):
    """SIH's GPS (sensor_gps_sim.cpp) reports eph 0.9 m, HDOP 0.7; PX4's GPS_RAW_INT stream sends
    eph = HDOP x 100 = 70 and h_acc = eph x 1000 = 900 mm. The companion takes off
    (AUTO.TAKEOFF), flies to the panel in OFFBOARD, reads 0.90 m from h_acc (never 0.70 m
    from eph), refuses to clean (0.10 m bound), and returns (AUTO.RTL): exit 4. Flown
    2026-12-17 on the PX4 fork UM-iRaL/PX4-Autopilot-2026 (main, SIH hexa-X): passed, 73 s.
    Before, `fly --connect` took every autopilot for ArduCopter unless told, and against PX4
    it never got ready ("vehicle not ready after 120 s: ekf_position", exit 2)."""
    from companion.link import read_tlog

    rec = _fly(tmp_path)
    tail = f"\n--- fly stderr ---\n{rec['err'][-3000:]}\n--- px4 ---\n{rec['autopilot'][-2000:]}"
    gps = [m for m in read_tlog(rec["fd"] / "flight.tlog") if m.get_type() == "GPS_RAW_INT"]
    assert gps, tail
    assert gps[-1].h_acc == 900 and gps[-1].eph == 70, (gps[-1].h_acc, gps[-1].eph)
    assert rec["rc"] == 4, tail
    assert rec["summary"]["flavor"] == "px4"     # from the HEARTBEAT: no --flavor given
    # the η witness's layout as SIH numbers its rotors (CA_ROTORi, clockwise from
    # front-right, PWM_MAIN_FUNCn 101-106), not ArduPilot's order; its PWM fixed at
    # 1000-2000 (pwm_out_sim has no PWM_MAIN_MIN/MAX), THR_MDL_FAC 0
    c30 = round(math.cos(math.radians(30)), 4)
    assert rec["summary"]["motor_witness"] == {
        "layout": "px4", "channels": [1, 2, 3, 4, 5, 6],
        "x": [c30, 0.0, -c30, -c30, 0.0, c30], "thrust_curve": "px4-linear-sim-pwm"}, tail
    (p,) = rec["summary"]["panels"]
    assert p["status"] == "skipped", tail
    assert p["reason"] == "position accuracy 0.90 m (reported) > 0.10 m: refused to clean", tail
