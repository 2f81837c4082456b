"""`fly --sim --signing-key FILE` end to end (issue 13): the companion and the simulated
autopilot sign every frame, the simulator enforces signing as ArduPilot does, and an unsigned
takeover sent to the autopilot in the middle of a stroke changes nothing."""

from __future__ import annotations

import os
import socket
from pathlib import Path

import pytest
from pymavlink import mavutil
from pymavlink.dialects.v20 import ardupilotmega as mav

from companion.vehicle import decode_mode
from helpers.flights import fly


def _free_udp_port() -> int:
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()
    return port


def _frames(tlog: Path, key: bytes | None) -> list:
    """The tlog's messages read by pymavlink, with ``key``: only validly signed frames pass."""
    m = mavutil.mavlink_connection(str(tlog), dialect="ardupilotmega", robust_parsing=True)
    if key is not None:
        # the log is read after the fact: accept the streams from the signing epoch on (the
        # default, "now", would call every stream of a flight minutes old a replay)
        m.setup_signing(key, sign_outgoing=False, initial_timestamp=0)
    out = []
    try:
        while (msg := m.recv_msg()) is not None:
            if msg.get_type() != "BAD_DATA":
                out.append(msg)
    finally:
        m.close()
    return out


class _UnsignedTakeover:
    """World hook: a second into the first stroke, an attacker on the simulator's second
    (ground-station) port sends unsigned LOITER, disarm and RTL, each twice."""

    def __init__(self, port: int):
        self.port = port
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.link = mav.MAVLink(None, srcSystem=255, srcComponent=190)
        self.on: float | None = None
        self.sent_at: float | None = None

    def __call__(self, world) -> None:
        world.on_step(self._step)

    def _step(self, w) -> None:
        if self.on is None and w.arm.brush_duty > 0:
            self.on = w.t
        if self.sent_at is None and self.on is not None and w.t - self.on > 1.0:
            loiter = 5  # ArduCopter LOITER
            msgs = [mav.MAVLink_set_mode_message(1, mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
                                                 loiter),
                    mav.MAVLink_command_long_message(1, 1, mav.MAV_CMD_COMPONENT_ARM_DISARM, 0,
                                                     0, 21196, 0, 0, 0, 0, 0),
                    mav.MAVLink_command_long_message(1, 1, mav.MAV_CMD_NAV_RETURN_TO_LAUNCH,
                                                     0, 0, 0, 0, 0, 0, 0, 0)]
            for _ in range(2):
                for m in msgs:
                    self.sock.sendto(m.pack(self.link), ("127.0.0.1", self.port))
            self.sent_at = w.t


@pytest.mark.slow
def test_fly_sim_signed_end_to_end_and_an_unsigned_takeover_changes_nothing(tmp_path):
    key = os.urandom(32)
    kf = tmp_path / "mavlink.key"
    kf.write_text(key.hex())
    kf.chmod(0o600)
    port = _free_udp_port()
    attack = _UnsignedTakeover(port)
    s = fly(tmp_path, narrow=True, hook=attack, signing_key=str(kf),
            sim_endpoints=["udpin:127.0.0.1:0", f"udpin:127.0.0.1:{port}"])
    assert attack.sent_at is not None, "the attack was never sent"
    # the takeover was refused: the stroke went on, the panel is cleaned, no pilot takeover
    assert s["completed"] is True and s["panels"][0]["status"] == "cleaned", s
    assert "pilot_takeover" not in (s.get("faults") or {}), s["faults"]
    tlog = tmp_path / "f" / "flight.tlog"
    signed = _frames(tlog, key)
    anyhow = _frames(tlog, None)
    # every frame both ways was signed with the key (pymavlink with the key drops any other)
    assert len(anyhow) > 1000 and len(signed) == len(anyhow)
    assert all(m.get_signed() for m in signed)
    modes = {decode_mode("arducopter", m.base_mode, m.custom_mode) for m in signed
             if m.get_type() == "HEARTBEAT" and m.get_srcComponent() == 1}
    assert "LOITER" not in modes and "RTL" in modes     # RTL: the companion's, at the end
    # the same key read as another key: nothing passes
    assert _frames(tlog, bytes(32)) == []
