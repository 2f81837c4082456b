"""Optional: the example flight against a real ArduCopter SITL, when one is given.

Set ``PANELSWEEP_ARDUPILOT_SITL`` to an ``arducopter`` SITL binary (built outside this repo:
DEVELOPERS.md) and, unless the binary sits in its ArduPilot tree's ``build/sitl/bin``,
``PANELSWEEP_ARDUPILOT_DEFAULTS`` to its parameter files, comma-separated (ArduPilot's
``Tools/autotest/default_params/copter.parm,copter-hexa.parm,copter-X.parm``). Without them
every test here is skipped, saying so; CI has none. Nothing is downloaded.

Each test starts SITL itself inside a fresh network namespace (``unshare -n``, loopback only:
SITL's TCP port listens on every interface), runs ``panelsweep fly MISSION --connect
tcp://127.0.0.1:5760 --hardware sim`` there, and ends SITL and everything in the namespace
when done, whatever happened. SITL's home is the mission's origin (ArduPilot's `--home`).

- plain: SITL's own hexa-X physics; the arm, slider and brush are the standalone simulated
  machine in the companion's process (they do not load the vehicle);
- coupled: SITL ``--model JSON`` with the companion hosting sim_bridge's coupled plant
  (``--physics-for-ardupilot``), so ArduPilot's EKF and controllers fly the machine the
  companion drives, brush contact and all.
"""

from __future__ import annotations

import json
import math
import os
import shlex
import shutil
import subprocess
from pathlib import Path

import pytest

from helpers.flights import PANEL, TINY
from helpers.netns import fly_beside_autopilot

SITL = os.environ.get("PANELSWEEP_ARDUPILOT_SITL", "")
FLIGHT_TIMEOUT_S = float(os.environ.get("PANELSWEEP_ARDUPILOT_TIMEOUT_S", "600"))
MISSION = (TINY.replace("name: tiny", "name: sitl")
           + PANEL.format(pid="S1", east=1.0, w=0.10, length=0.15))


def _defaults() -> list[str] | None:
    given = os.environ.get("PANELSWEEP_ARDUPILOT_DEFAULTS", "")
    if given:
        return [p for p in given.split(",") if p]
    # <ardupilot>/build/sitl/bin/arducopter -> <ardupilot>/Tools/autotest/default_params
    up = Path(SITL).resolve().parents
    if len(up) < 4:
        return None
    d = up[3] / "Tools" / "autotest" / "default_params"
    files = [d / n for n in ("copter.parm", "copter-hexa.parm", "copter-X.parm")]
    return [str(f) for f in files] if all(f.is_file() for f in files) else None


def _why_not() -> str | None:
    if not SITL:
        return ("no external autopilot SITL: set PANELSWEEP_ARDUPILOT_SITL=/path/to/arducopter "
                "(and PANELSWEEP_ARDUPILOT_DEFAULTS=copter.parm,copter-hexa.parm,copter-X.parm) "
                "to fly against it; DEVELOPERS.md says how to build one")
    if not (os.path.isfile(SITL) and os.access(SITL, os.X_OK)):
        return f"PANELSWEEP_ARDUPILOT_SITL={SITL}: not an executable file"
    if _defaults() is None:
        return (f"PANELSWEEP_ARDUPILOT_SITL={SITL} is not in an ArduPilot tree's build/sitl/bin: "
                "set PANELSWEEP_ARDUPILOT_DEFAULTS to its copter.parm,copter-hexa.parm,"
                "copter-X.parm")
    missing = [p for p in _defaults() or [] if not os.path.isfile(p)]
    if missing:
        return f"PANELSWEEP_ARDUPILOT_DEFAULTS: no such file {missing[0]}"
    if shutil.which("unshare") is None or shutil.which("ip") is None:
        return ("needs unshare and ip (util-linux, iproute2) to run SITL in its own network "
                "namespace")
    probe = subprocess.run(["unshare", "-n", "true"], capture_output=True)
    if probe.returncode != 0:
        return ("cannot make a network namespace (unshare -n: "
                f"{probe.stderr.decode().strip() or probe.returncode}); SITL would listen on "
                "every interface")
    return None


_WHY_NOT = _why_not()
pytestmark = pytest.mark.skipif(_WHY_NOT is not None, reason=_WHY_NOT or "")


RTK_GPS = {"SIM_GPS1_ACC": 0.02}
"""SITL's simulated u-blox reports fix type 6 (RTK fixed) but h_acc 300 mm by default
(SIM_GPS1_ACC 0.3, libraries/SITL/SIM_GPS.cpp); an RTK receiver's 2 cm is set for the flights
that must clean."""


def _pitch_tuned() -> dict[str, float]:
    """ArduCopter's stock hexa rate gains in roll and, in pitch, those times the ratio the
    coupled machine needs (companion.tuning: its pitch inertia is 4x its roll inertia with the
    arm and counterweight on). With the stock pitch gains ArduPilot oscillated ±55° in pitch
    from the first transit until its EKF failsafe landed it (2026-12-17); an operator would run
    AUTOTUNE, whose result this stands in for."""
    from companion.loops import stow_pose
    from companion.tuning import scaled_pitch_gains
    from mission.airframe import load_airframe
    from mission.cog import static_slider_setpoint
    from mission.motors import pitch_roll_gain_ratio

    af = load_airframe("f550")
    q = stow_pose(af)
    k = pitch_roll_gain_ratio(af, q, float(static_slider_setpoint(af, q)))
    return scaled_pitch_gains({"P": 0.135, "I": 0.135, "D": 0.0036}, k)


def _fly(tmp_path: Path, coupled: bool, params: dict[str, float] | None = None) -> dict:
    """SITL and the companion in one network namespace; returns the run's record. ``params``:
    SITL parameters on top of the defaults (a parameter file after ArduPilot's own)."""
    from mission.loader import load_mission

    mission = tmp_path / "sitl.yaml"
    mission.write_text(MISSION)
    lat, lon, alt = load_mission(mission).origin
    files = list(_defaults() or [])
    if params:
        extra = tmp_path / "extra.parm"
        extra.write_text("".join(f"{k} {v}\n" for k, v in params.items()))
        files.append(str(extra))
    defaults = ",".join(files)
    model = "JSON" if coupled else "hexax"
    sitl = [SITL, "--model", model, "--home", f"{lat},{lon},{alt},0", "--defaults", defaults,
            "-w", "--speedup", "1", "-I0"]
    return fly_beside_autopilot(
        tmp_path, mission, "tcp://127.0.0.1:5760", shlex.join(sitl), FLIGHT_TIMEOUT_S,
        wait="for i in $(seq 300); do ss -ltn | grep -q ':5760 ' && break; sleep 0.1; done",
        fly_args=("--physics-for-ardupilot",) if coupled else ())


def observations(tlog: Path) -> dict:
    """What the real autopilot said, from the flight's tlog, for the record (printed with
    ``pytest -s``; the point of flying it): message types and counts, the GPS fields, home and
    origin altitudes, seconds from the first heartbeat to armed, the STATUSTEXTs."""
    from companion.link import read_tlog

    msgs = [m for m in read_tlog(tlog) if m.get_srcSystem() == 1 and m.get_srcComponent() == 1]
    if not msgs:
        return {"messages": 0}
    t0 = msgs[0]._timestamp
    counts: dict[str, int] = {}
    for m in msgs:
        counts[m.get_type()] = counts.get(m.get_type(), 0) + 1
    gps = [m for m in msgs if m.get_type() == "GPS_RAW_INT"]
    armed = [m._timestamp - t0 for m in msgs if m.get_type() == "HEARTBEAT"
             and m.base_mode & 128]
    home = [m for m in msgs if m.get_type() == "HOME_POSITION"]
    origin = [m for m in msgs if m.get_type() == "GPS_GLOBAL_ORIGIN"]
    return {
        "messages": counts,
        "gps_last": None if not gps else {k: getattr(gps[-1], k, None) for k in (
            "fix_type", "eph", "epv", "h_acc", "v_acc", "satellites_visible", "alt")},
        "home_alt_m": None if not home else home[-1].altitude / 1000,
        "home_local_ned": None if not home else (home[-1].x, home[-1].y, home[-1].z),
        "origin_alt_m": None if not origin else origin[-1].altitude / 1000,
        "armed_after_s": None if not armed else round(armed[0], 1),
        "statustext": [m.text for m in msgs if m.get_type() == "STATUSTEXT"][:40],
    }


def _check_flight(rec: dict) -> dict:
    tlog = rec["fd"] / "flight.tlog"
    if tlog.exists():
        print(json.dumps(observations(tlog), indent=1, default=str))
    tail = f"\n--- fly stderr ---\n{rec['err'][-3000:]}\n--- sitl ---\n{rec['autopilot'][-2000:]}"
    assert rec["rc"] == 0, f"fly exit {rec['rc']}{tail}"
    s = rec["summary"]
    assert s is not None, tail
    assert s["completed"] is True and s["ended_by"] == "rtl", tail
    (p,) = s["panels"]
    assert p["status"] == "cleaned" and p["strokes_done"] == p["strokes_planned"] == 2, tail
    return s


def test_stock_sitl_gps_is_refused_by_its_h_acc_not_its_hdop(tmp_path: Path):
    """Stock SITL GPS: fix type 6, HDOP 1.21 (eph 121), h_acc 300 mm. The companion reads the
    accuracy from h_acc (0.30 m > the 0.10 m bound: the panel is skipped, the vehicle returns,
    exit 4), never from eph (which the first wave read as 1.21 m)."""
    rec = _fly(tmp_path, coupled=False)
    obs = observations(rec["fd"] / "flight.tlog")
    gps = obs["gps_last"]
    assert gps["h_acc"] == 300 and gps["eph"] != 30, gps
    assert rec["rc"] == 4, rec["err"][-2000:]
    (p,) = rec["summary"]["panels"]
    assert p["status"] == "skipped"
    assert p["reason"] == "position accuracy 0.30 m (reported) > 0.10 m: refused to clean"
    assert rec["summary"]["ended_by"] == "rtl"


def _companion_said(rec: dict) -> list[str]:
    from companion.link import read_tlog

    return [m.text for m in read_tlog(rec["fd"] / "flight.tlog")
            if m.get_type() == "STATUSTEXT" and m.get_srcComponent() == 191]


def test_example_flight_on_arducopter_sitl(tmp_path: Path):
    """SITL's own hexa-X physics (no arm on it) with stock gains: the flight cleans; the
    companion, which flies an f550 with its arm, reads ATC_RAT_RLL_P / ATC_RAT_PIT_P (0.135
    both) and warns that pitch is too soft for that machine (companion.tuning)."""
    rec = _fly(tmp_path, coupled=False, params=RTK_GPS)
    s = _check_flight(rec)
    assert s["contact_source"] == "estimate"
    assert s["panels"][0]["cleaned_fraction"] > 0.95
    assert any(t.startswith("PS tune pitch: PIT/RLL 1.00 want 3.50") for t in _companion_said(rec))
    # the η witness's layout and thrust curve as ArduCopter's parameters give them: hexa-X
    # (FRAME_CLASS 2, FRAME_TYPE 1), motors 1-6 on SERVO1-6 (SERVOn_FUNCTION 33-38)
    c30 = round(math.cos(math.radians(30)), 4)
    assert s["motor_witness"] == {"layout": "ardupilot", "channels": [1, 2, 3, 4, 5, 6],
                                  "x": [0.0, 0.0, c30, -c30, c30, -c30],
                                  "thrust_curve": "autopilot"}


def test_example_flight_on_arducopter_sitl_flying_the_coupled_plant(tmp_path: Path):
    """ArduPilot's EKF and controllers fly our coupled plant (arm, slider, brush contact), with
    its pitch rate gains scaled for the machine's pitch inertia (:func:`_pitch_tuned`; with
    the stock ones it oscillated ±55° in pitch until the EKF failsafe landed it). Flown
    2026-12-17 at load ~20: cleaned 98.7 %, pitch -2.5° to +1.4° while brushing. Plant and
    companion share one process here and ran at ~0.6x real time, so the companion saw the
    heartbeat stop for ~1 s twice (link_lost, cleared; ``--auto-resume`` goes on)."""
    rec = _fly(tmp_path, coupled=True, params={**RTK_GPS, **_pitch_tuned()})
    s = _check_flight(rec)
    assert not any(t.startswith("PS tune pitch") for t in _companion_said(rec))
    assert "JSON received" in rec["autopilot"]    # SIM_JSON read our replies
    assert s["contact_source"] == "sim"      # the plant's own brush contact record
    assert s["panels"][0]["cleaned_fraction"] > 0.9
