"""Control from the ground station: a pymavlink GCS (mavutil, system 255) commands the
companion's link (component 191): every request in every executor phase, the ACK codes, the
STATUSTEXT reasons, refused senders, signing, and the parameter protocol with persistence."""

from __future__ import annotations

import asyncio
import functools
import json
import math
import os

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mav

from companion import gcs
from companion.gcs import (
    GroundControl,
    MissionState,
    OperatorCommand,
    Request,
    decide,
    request_for,
)
from companion.link import MavLink
from companion.params import ParamError, ParamStore, default_params
from helpers.link_peer import KEY, Peer
from sim_bridge.clock import run_lockstep


def lockstep(fn):
    """Run an ``async def`` test on the virtual-time loop (fixtures still injected)."""
    @functools.wraps(fn)
    def wrapper(*a, **kw):
        return run_lockstep(fn(*a, **kw))
    return wrapper

PHASES = ("wait_vehicle", "takeoff", "transit", "approach", "settle", "clean", "reposition",
          "retract", "paused", "hold", "back_off", "return", "done")
A, T, D = mav.MAV_RESULT_ACCEPTED, mav.MAV_RESULT_TEMPORARILY_REJECTED, mav.MAV_RESULT_DENIED

#: the documented table (docs/gcs-commands.md): request -> phase -> MAV_RESULT
TABLE = {
    Request.PAUSE: {"wait_vehicle": T, "takeoff": T, "return": D, "done": D},
    Request.RESUME: {"return": D, "done": D},
    Request.START: {"return": D, "done": D},
    Request.SKIP: {"wait_vehicle": T, "takeoff": T, "retract": T, "return": D, "done": D},
    Request.ABORT: {"done": D},
}


def test_constants_are_the_mavlink_ones():
    assert gcs.MAV_CMD_MISSION_START == mav.MAV_CMD_MISSION_START
    assert gcs.MAV_CMD_DO_PAUSE_CONTINUE == mav.MAV_CMD_DO_PAUSE_CONTINUE
    assert gcs.MAV_CMD_USER_1 == mav.MAV_CMD_USER_1
    assert gcs.MAV_CMD_NAV_RETURN_TO_LAUNCH == mav.MAV_CMD_NAV_RETURN_TO_LAUNCH
    assert (gcs.MAV_RESULT_ACCEPTED, gcs.MAV_RESULT_TEMPORARILY_REJECTED,
            gcs.MAV_RESULT_DENIED) == (A, T, D)
    assert gcs.MAV_PARAM_ERROR_PERMISSION_DENIED == mav.MAV_PARAM_ERROR_PERMISSION_DENIED
    assert gcs.MAV_PARAM_ERROR_VALUE_OUT_OF_RANGE == mav.MAV_PARAM_ERROR_VALUE_OUT_OF_RANGE
    assert gcs.MAV_PARAM_ERROR_DOES_NOT_EXIST == mav.MAV_PARAM_ERROR_DOES_NOT_EXIST


@pytest.mark.parametrize("request_", list(Request))
@pytest.mark.parametrize("phase", PHASES)
def test_decision_table(request_, phase):
    result, reason = decide(request_, MissionState(phase))
    assert result == TABLE[request_].get(phase, A)
    assert (reason == "") == (result == A)


def test_resume_needs_the_vehicle_back():
    r, why = decide(Request.RESUME, MissionState("paused", in_control=False))
    assert r == T and "pilot has control" in why
    assert decide(Request.RESUME, MissionState("paused", in_control=True))[0] == A


def test_pause_continue_param1():
    assert request_for(mav.MAV_CMD_DO_PAUSE_CONTINUE, 0) is Request.PAUSE
    assert request_for(mav.MAV_CMD_DO_PAUSE_CONTINUE, 1) is Request.RESUME
    assert request_for(mav.MAV_CMD_DO_PAUSE_CONTINUE, 2) is None   # the spec: invalid
    assert request_for(mav.MAV_CMD_NAV_LAND, 0) is None


class Companion:
    """The companion's link (udpin, component 191) with GroundControl over a settable state."""

    def __init__(self, link: MavLink, store: ParamStore | None, allowed=(255,)):
        self.link = link
        self.phase = "transit"
        self.in_control = True
        self.queue: asyncio.Queue[OperatorCommand] = asyncio.Queue()
        self.gc = GroundControl(link, lambda: MissionState(self.phase, self.in_control),
                                self.queue, allowed_systems=allowed, params=store)
        self.gc.start()


async def _pair(tmp_path, *, key=None, gcs_key=None, system=255, allowed=(255,)):
    link = await MavLink.connect("udpin://127.0.0.1:0", system_id=1, signing_key=key)
    store = ParamStore(default_params(press_m=0.052, press_max_m=0.106),
                       tmp_path / "params.json")
    comp = Companion(link, store, allowed)
    ground = Peer(f"udpout:127.0.0.1:{link.local_address[1]}", system=system, component=190,
                  key=gcs_key)
    ground.mav.heartbeat_send(mav.MAV_TYPE_GCS, mav.MAV_AUTOPILOT_INVALID, 0, 0, 0)
    await asyncio.sleep(0.2)
    return comp, ground


async def _command(ground: Peer, cmd: int, p1: float = 0.0, comp: int = 191):
    start = len(ground.received)
    ground.mav.command_long_send(1, comp, cmd, 0, p1, 0, 0, 0, 0, 0, 0)
    return await ground.wait("COMMAND_ACK", 2.0, cond=lambda m: m.command == cmd, start=start)


async def _close(comp: Companion, ground: Peer) -> None:
    ground.close()
    await comp.gc.close()
    await comp.link.close()


CMDS = [(Request.START, mav.MAV_CMD_MISSION_START, 0), (Request.RESUME,
        mav.MAV_CMD_DO_PAUSE_CONTINUE, 1), (Request.PAUSE, mav.MAV_CMD_DO_PAUSE_CONTINUE, 0),
        (Request.SKIP, mav.MAV_CMD_USER_1, 0), (Request.ABORT, mav.MAV_CMD_NAV_RETURN_TO_LAUNCH, 0)]


@lockstep
async def test_each_command_in_each_phase_over_mavlink(tmp_path):
    """The GCS gets the table's MAV_RESULT in every phase; an accepted request reaches the queue
    as an OperatorCommand from (255, 190); a refused one explains itself in a STATUSTEXT."""
    comp, ground = await _pair(tmp_path)
    try:
        for phase in PHASES:
            comp.phase = phase
            for req, cmd, p1 in CMDS:
                start = len(ground.received)
                ack = await _command(ground, cmd, p1)
                want = TABLE[req].get(phase, A)
                assert ack.result == want, (req, phase)
                assert (ack.target_system, ack.target_component) == (255, 190)
                if want == A:
                    got = comp.queue.get_nowait()
                    assert got.request is req and got.sender == (255, 190)
                else:
                    assert comp.queue.empty()
                    txt = await ground.wait("STATUSTEXT", 2.0, start=start)
                    assert f"PS {req.value} refused" in txt.text
        # DO_PAUSE_CONTINUE with param1 = 2 is invalid (spec): DENIED, nothing queued
        comp.phase = "clean"
        assert (await _command(ground, mav.MAV_CMD_DO_PAUSE_CONTINUE, 2)).result == D
        assert comp.queue.empty()
        # an unmapped command to 191: UNSUPPORTED (the link's answer)
        assert (await _command(ground, mav.MAV_CMD_NAV_LAND)).result == \
            mav.MAV_RESULT_UNSUPPORTED
        # a command for the autopilot (component 1) is not ours: no ACK from the companion
        start = len(ground.received)
        ground.mav.command_long_send(1, 1, mav.MAV_CMD_NAV_RETURN_TO_LAUNCH, 0, 0, 0, 0, 0, 0,
                                     0, 0)
        with pytest.raises(TimeoutError):
            await ground.wait("COMMAND_ACK", 1.0, start=start)
        assert comp.queue.empty()
    finally:
        await _close(comp, ground)


@lockstep
async def test_resume_while_the_pilot_has_it(tmp_path):
    comp, ground = await _pair(tmp_path)
    try:
        comp.phase, comp.in_control = "paused", False
        start = len(ground.received)
        assert (await _command(ground, mav.MAV_CMD_DO_PAUSE_CONTINUE, 1)).result == T
        txt = await ground.wait("STATUSTEXT", 2.0, start=start)
        assert "pilot has control" in txt.text
        comp.in_control = True
        assert (await _command(ground, mav.MAV_CMD_DO_PAUSE_CONTINUE, 1)).result == A
    finally:
        await _close(comp, ground)


@lockstep
async def test_sender_not_allowed_is_denied(tmp_path):
    comp, ground = await _pair(tmp_path, system=42)
    try:
        start = len(ground.received)
        for _req, cmd, p1 in CMDS:
            assert (await _command(ground, cmd, p1)).result == D
        assert comp.queue.empty() and comp.gc.refused["sender"] == len(CMDS)
        txt = await ground.wait("STATUSTEXT", 2.0, start=start)
        assert "sysid 42 refused" in txt.text
        # and it cannot set a parameter either
        start = len(ground.received)
        ground.mav.param_set_send(1, 191, b"PS_SLD_KP", 150.0, mav.MAV_PARAM_TYPE_REAL32)
        err = await ground.wait("PARAM_ERROR", 2.0, start=start)
        assert err.error == mav.MAV_PARAM_ERROR_PERMISSION_DENIED
        assert comp.gc.params["PS_SLD_KP"] == 200.0
    finally:
        await _close(comp, ground)


@lockstep
async def test_signing_on_only_signed_commands_count(tmp_path):
    """With signing on, an unsigned GCS gets no ACK at all (the link drops its frames) and
    nothing is queued; the same GCS with the key is obeyed."""
    comp, ground = await _pair(tmp_path, key=KEY)
    try:
        start = len(ground.received)
        ground.mav.command_long_send(1, 191, mav.MAV_CMD_DO_PAUSE_CONTINUE, 0, 0, 0, 0, 0, 0,
                                     0, 0)
        await asyncio.sleep(1.0)
        assert not [m for m in ground.received[start:] if m.get_type() == "COMMAND_ACK"]
        assert comp.queue.empty() and comp.link.stats.rejected_unsigned >= 1
    finally:
        ground.close()
    signed = Peer(f"udpout:127.0.0.1:{comp.link.local_address[1]}", system=255, component=190,
                  key=KEY)
    try:
        ack = await _command(signed, mav.MAV_CMD_DO_PAUSE_CONTINUE, 0)
        assert ack.result == A and ack.get_signed()
        assert comp.queue.get_nowait().request is Request.PAUSE
    finally:
        signed.close()
        await comp.gc.close()
        await comp.link.close()


def test_unsigned_frame_denied_when_the_link_signs(tmp_path):
    """Defence in depth: a frame that reaches GroundControl unsigned while the link signs
    (e.g. a link option letting commands through unsigned) is still not obeyed."""

    class Signing:
        sign_outgoing = True

    class FakeMav:
        signing = Signing()

    class Link:
        mav = FakeMav()
        system_id, component_id = 1, 191

    class Msg:
        command, param1 = mav.MAV_CMD_DO_PAUSE_CONTINUE, 0.0

        def get_srcSystem(self):
            return 255

        def get_srcComponent(self):
            return 190

        def get_signed(self):
            return False

    q: asyncio.Queue = asyncio.Queue()
    gc = GroundControl(Link(), lambda: MissionState("clean"), q,
                       notify=lambda text, sev: None)
    assert gc._on_command(Msg()) == D and q.empty() and gc.refused == {"unsigned": 1}


@lockstep
async def test_parameter_protocol(tmp_path):
    """PARAM_REQUEST_LIST lists every parameter with index/count and 16-char ids; READ by id and
    index; SET range-checked with the files' rule, persisted, refused while brushing."""
    comp, ground = await _pair(tmp_path)
    store = comp.gc.params
    try:
        start = len(ground.received)
        ground.mav.param_request_list_send(1, 191)
        await asyncio.sleep(0.5)
        vals = [m for m in ground.received[start:] if m.get_type() == "PARAM_VALUE"]
        assert [m.param_id for m in vals] == [d.id for d in store.defs]
        assert {m.param_count for m in vals} == {len(store)}
        assert [m.param_index for m in vals] == list(range(len(store)))
        by_id = {m.param_id: m for m in vals}
        assert by_id["PS_SLD_KP"].param_value == 200.0
        assert by_id["PS_PRESS_M"].param_value == pytest.approx(0.052)
        assert by_id["PS_AUTO_RESUME"].param_type == mav.MAV_PARAM_TYPE_UINT8
        assert by_id["PS_MAX_TILT_DEG"].param_type == mav.MAV_PARAM_TYPE_REAL32
        assert all(len(d.id) <= 16 for d in store.defs)
        # read by id and by index
        start = len(ground.received)
        ground.mav.param_request_read_send(1, 191, b"PS_MAX_POS_ERR", -1)
        m = await ground.wait("PARAM_VALUE", 2.0, start=start)
        assert m.param_id == "PS_MAX_POS_ERR" and m.param_value == pytest.approx(0.25)
        start = len(ground.received)
        ground.mav.param_request_read_send(1, 191, b"", 0)
        assert (await ground.wait("PARAM_VALUE", 2.0, start=start)).param_id == "PS_SLD_KP"
        start = len(ground.received)
        ground.mav.param_request_read_send(1, 191, b"PS_NOPE", -1)
        err = await ground.wait("PARAM_ERROR", 2.0, start=start)
        assert err.error == mav.MAV_PARAM_ERROR_DOES_NOT_EXIST
        # set: applied, answered with PARAM_VALUE, persisted atomically
        seen: list[tuple[str, float]] = []
        store.on_change(lambda pid, v: seen.append((pid, v)))
        comp.phase = "transit"
        start = len(ground.received)
        ground.mav.param_set_send(1, 191, b"PS_MAX_TILT_DEG", 12.5, mav.MAV_PARAM_TYPE_REAL32)
        m = await ground.wait("PARAM_VALUE", 2.0, start=start)
        assert (m.param_id, m.param_value) == ("PS_MAX_TILT_DEG", 12.5)
        assert seen == [("PS_MAX_TILT_DEG", 12.5)]
        assert json.loads((tmp_path / "params.json").read_text()) == {"PS_MAX_TILT_DEG": 12.5}
        # the one file policy: the process umask (README "Files"), 0644 under 022
        mask = os.umask(0o022)
        os.umask(mask)
        assert (tmp_path / "params.json").stat().st_mode & 0o777 == 0o666 & ~mask
        # out of range: PARAM_ERROR, unchanged PARAM_VALUE, the rule in a STATUSTEXT
        start = len(ground.received)
        ground.mav.param_set_send(1, 191, b"PS_MAX_TILT_DEG", 60.0, mav.MAV_PARAM_TYPE_REAL32)
        err = await ground.wait("PARAM_ERROR", 2.0, start=start)
        assert err.error == mav.MAV_PARAM_ERROR_VALUE_OUT_OF_RANGE
        m = await ground.wait("PARAM_VALUE", 2.0, start=start)
        assert m.param_value == 12.5
        txt = await ground.wait("STATUSTEXT", 2.0, start=start)
        assert "PS_MAX_TILT_DEG = 60 deg: must be in (0, 45]" in txt.text
        # while brushing: refused, nothing changes
        comp.phase = "clean"
        start = len(ground.received)
        ground.mav.param_set_send(1, 191, b"PS_SLD_KP", 150.0, mav.MAV_PARAM_TYPE_REAL32)
        err = await ground.wait("PARAM_ERROR", 2.0, start=start)
        assert err.error == mav.MAV_PARAM_ERROR_PERMISSION_DENIED
        txt = await ground.wait("STATUSTEXT", 2.0, start=start)
        assert "brushing" in txt.text and store["PS_SLD_KP"] == 200.0
        assert seen == [("PS_MAX_TILT_DEG", 12.5)]
    finally:
        await _close(comp, ground)
    # the next flight starts from the persisted value
    again = ParamStore(default_params(), tmp_path / "params.json")
    assert again["PS_MAX_TILT_DEG"] == 12.5 and again["PS_SLD_KP"] == 200.0


def test_param_file_checked_like_any_file(tmp_path):
    p = tmp_path / "params.json"
    p.write_text(json.dumps({"PS_MAX_POS_ERR": -1}))
    with pytest.raises(ParamError, match=r"params.json: PS_MAX_POS_ERR = -1 m: must be in"):
        ParamStore(default_params(), p)
    p.write_text(json.dumps({"PS_BOGUS": 1}))
    with pytest.raises(ParamError, match="PS_BOGUS = 1: not a panelsweep parameter"):
        ParamStore(default_params(), p)
    p.write_text(json.dumps({"PS_AUTO_RESUME": 0.5}))
    with pytest.raises(ParamError, match="must be 0 or 1"):
        ParamStore(default_params(), p)
    p.write_text("{not json")
    with pytest.raises(ParamError, match="cannot read the parameters"):
        ParamStore(default_params(), p)
    s = ParamStore(default_params())
    for bad in (math.nan, math.inf, "x"):
        with pytest.raises(ParamError):
            s.set("PS_SLD_KI", bad)


def test_shipped_qgc_actions_file_maps_to_every_request():
    """deploy/qgc-mavlink-actions.json is QGC's MavlinkActions format and each button sends a
    command the companion maps to the request its label names (params QGC leaves out are 0)."""
    from pathlib import Path

    root = Path(__file__).resolve().parents[2]
    doc = json.loads((root / "deploy" / "qgc-mavlink-actions.json").read_text())
    assert doc["fileType"] == "MavlinkActions" and doc["version"] == 1
    got = {}
    for a in doc["actions"]:
        assert {"label", "description", "mavCmd"} <= set(a) and a["compId"] == 191
        got[a["label"]] = request_for(a["mavCmd"], float(a.get("param1", 0.0)))
    assert got == {"PS start/resume": Request.START, "PS pause": Request.PAUSE,
                   "PS resume": Request.RESUME, "PS skip panel": Request.SKIP,
                   "PS abort (RTL)": Request.ABORT}
    guide = (root / "deploy" / "OPERATOR.md").read_text()
    for line in ("long MISSION_START", "long DO_PAUSE_CONTINUE 0", "long DO_PAUSE_CONTINUE 1",
                 "long USER_1", "long NAV_RETURN_TO_LAUNCH", "set target_component 191"):
        assert line in guide
    for name in ("MISSION_START", "DO_PAUSE_CONTINUE", "USER_1", "NAV_RETURN_TO_LAUNCH"):
        assert getattr(mav, "MAV_CMD_" + name) in gcs.COMMAND_MAP
