"""MAVLink 2 signing as a setting (issue 13): the key file's permissions, the simulated autopilot
enforcing signing as ArduPilot's GCS_Signing.cpp does (unsigned input refused but RADIO_STATUS /
RADIO, replays refused), with real sockets."""

from __future__ import annotations

import asyncio
import os
import socket
import time
from pathlib import Path

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from companion.cli import main
from companion.link import SigningKeyError, load_private_signing_key
from sim_bridge.server import start_sim

KEY = bytes(range(32))
EXAMPLES = Path(__file__).resolve().parents[2] / "examples"


def _key(tmp_path: Path, mode: int) -> Path:
    p = tmp_path / "link.key"
    p.write_text(KEY.hex())
    p.chmod(mode)
    return p


@pytest.mark.parametrize("mode", [0o644, 0o640, 0o604, 0o660])
def test_group_or_world_readable_key_is_refused_before_anything_runs(tmp_path, capsys,
                                                                      monkeypatch, mode):
    key = _key(tmp_path, mode)
    monkeypatch.chdir(tmp_path)
    code = main(["fly", "--sim", str(EXAMPLES / "rooftop-3.yaml"), "--quiet",
                 "--signing-key", str(key)])
    err = capsys.readouterr().err
    assert code == 2
    (line,) = err.strip().splitlines()
    assert str(key) in line and f"{mode:04o}" in line and "chmod 600" in line
    assert KEY.hex() not in err
    assert sorted(os.listdir(tmp_path)) == ["link.key"]


def test_private_key_loads_and_a_bad_one_is_named(tmp_path):
    assert load_private_signing_key(_key(tmp_path, 0o600)) == KEY
    bad = tmp_path / "short.key"
    bad.write_bytes(b"x" * 5)
    bad.chmod(0o600)
    with pytest.raises(SigningKeyError) as ei:
        load_private_signing_key(bad)
    assert "32 raw bytes" in str(ei.value) and "xxxxx" not in str(ei.value)


def test_sim_signing_key_option_refuses_a_readable_key(tmp_path, capsys):
    code = main(["sim", "--signing-key", str(_key(tmp_path, 0o644)), "--duration", "1"])
    assert code == 2 and "chmod 600" in capsys.readouterr().err


class _Client:
    def __init__(self, port: int, key: bytes | None, sysid: int = 255, link_id: int = 0):
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.to = ("127.0.0.1", port)
        self.mav = mavlink2.MAVLink(None, srcSystem=sysid, srcComponent=190)
        if key is not None:
            s = self.mav.signing
            s.secret_key, s.link_id, s.sign_outgoing = key, link_id, True
            s.timestamp = int((time.time() - 1420070400) * 1e5)

    def send(self, msg) -> bytes:
        buf = msg.pack(self.mav)
        self.sock.sendto(buf, self.to)
        return buf

    def raw(self, buf: bytes) -> None:
        self.sock.sendto(buf, self.to)


def test_sim_enforces_signing_like_ardupilot():
    async def run() -> dict:
        async with start_sim("arducopter", endpoints=["udpin:127.0.0.1:0"],
                             signing_key=KEY) as sim:
            ap = sim.autopilot
            port = sim.endpoints[0].address[1]
            unsigned, wrong, signed = (_Client(port, None), _Client(port, bytes(32), 254),
                                       _Client(port, KEY, 253))
            mode0 = ap.mode
            loiter = 2   # ALT_HOLD: allowed without a position
            unsigned.send(mavlink2.MAVLink_set_mode_message(1, 1, loiter))
            unsigned.send(mavlink2.MAVLink_command_long_message(
                1, 1, mavlink2.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 21196, 0, 0, 0, 0, 0))
            unsigned.send(mavlink2.MAVLink_heartbeat_message(6, 8, 0, 0, 4, 3))
            unsigned.send(mavlink2.MAVLink_radio_status_message(200, 190, 0, 0, 0, 0, 0))
            wrong.send(mavlink2.MAVLink_set_mode_message(1, 1, loiter))
            await asyncio.sleep(0.3)
            after_attack = (ap.mode, ap.armed, ap.stats.rejected_unsigned,
                            ap.stats.by_type.get("RADIO_STATUS", 0))
            frame = signed.send(mavlink2.MAVLink_set_mode_message(1, 1, loiter))
            await asyncio.sleep(0.3)
            after_signed = ap.mode
            ap.mode = mode0
            rejected = ap.stats.rejected_unsigned
            signed.raw(frame)                      # the same signed frame again: a replay
            await asyncio.sleep(0.3)
            return {"mode0": mode0, "after_attack": after_attack, "after_signed": after_signed,
                    "replay_mode": ap.mode, "replay_rejected": ap.stats.rejected_unsigned
                    - rejected}

    r = asyncio.run(run())
    mode, armed, rejected, radio = r["after_attack"]
    assert mode == r["mode0"] and not armed            # nothing unsigned changed anything
    assert rejected == 4 and radio == 1                # 3 unsigned + 1 wrong key; RADIO_STATUS in
    assert r["after_signed"] == "ALT_HOLD"             # the signed SET_MODE is obeyed
    assert r["replay_mode"] == r["mode0"] and r["replay_rejected"] == 1
