"""Robustness of the simulated autopilot: random bytes, truncated and corrupted frames, unknown
message ids, wrong targets and NaN / infinite / absurd field values, over UDP and TCP.

Nothing may crash it (no handler error, tasks alive), every COMMAND_LONG addressed to it still
gets exactly one COMMAND_ACK, bad input is counted, and it flies normally afterwards.
"""

from __future__ import annotations

import asyncio
import math
import os
import random
import socket
import struct

os.environ.setdefault("MAVLINK20", "1")

from pymavlink import mavutil
from pymavlink.dialects.v20 import ardupilotmega as M

from sim_bridge.autopilot import SimAutopilot
from sim_bridge.clock import run_lockstep
from sim_bridge.server import start_sim
from sim_bridge.world import World

NAN, INF = math.nan, math.inf


def _encoder(sysid: int = 255, compid: int = 190) -> M.MAVLink:
    mav = M.MAVLink(None, srcSystem=sysid, srcComponent=compid)
    return mav


def _frames(rng: random.Random, mav: M.MAVLink) -> list[bytes]:
    """Valid frames of messages the autopilot handles, packed by pymavlink."""
    msgs = [
        mav.heartbeat_encode(6, 8, 0, 0, 0),
        mav.command_long_encode(1, 1, M.MAV_CMD_REQUEST_MESSAGE, 0, 148, 0, 0, 0, 0, 0, 0),
        mav.param_request_read_encode(1, 1, b"RTL_ALT", -1),
        mav.mission_request_list_encode(1, 1, 0),
        mav.set_position_target_local_ned_encode(0, 1, 1, 1, 2552, 1, 2, -3, 0, 0, 0, 0, 0, 0,
                                                 0, 0),
    ]
    return [m.pack(mav) for m in msgs]


def _unknown_frame(msgid: int = 60000, payload: bytes = b"\x01\x02\x03") -> bytes:
    # a well-formed MAVLink 2 frame of a message id no dialect defines (CRC cannot be checked)
    hdr = struct.pack("<BBBBBBBHB", 0xFD, len(payload), 0, 0, 7, 255, 190, msgid & 0xFFFF,
                      msgid >> 16)
    return hdr + payload + b"\x00\x00"


def _junk(rng: random.Random, frames: list[bytes]) -> bytes:
    kind = rng.randrange(6)
    if kind == 0:                       # pure noise, often with start markers in it
        data = bytearray(rng.randbytes(rng.randrange(1, 300)))
        for _ in range(rng.randrange(4)):
            data[rng.randrange(len(data))] = rng.choice((0xFD, 0xFE))
        return bytes(data)
    f = rng.choice(frames)
    if kind == 1:                       # truncated frame
        return f[: rng.randrange(1, len(f))]
    if kind == 2:                       # one corrupted byte (CRC, length or payload)
        b = bytearray(f)
        b[rng.randrange(len(b))] ^= 1 << rng.randrange(8)
        return bytes(b)
    if kind == 3:
        return _unknown_frame(rng.randrange(20000, 1 << 24))
    if kind == 4:                       # signed / unknown incompat flags
        b = bytearray(f)
        b[2] = rng.choice((0x01, 0x02, 0x80))
        return bytes(b)
    return rng.randbytes(rng.randrange(1, 8)) + f[: len(f) // 2] + f   # glued garbage


def test_random_bytes_truncated_corrupted_and_unknown_frames_udp_and_tcp():
    async def main():
        rng = random.Random(1234)
        world = World(seed=3)
        async with start_sim("arducopter", ["udpin:127.0.0.1:0", "tcpin:127.0.0.1:0"],
                             world=world) as sim:
            loop = asyncio.get_running_loop()
            udp = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            udp_addr = sim.endpoints[0].address
            r, w = await asyncio.open_connection(*sim.endpoints[1].address)
            mav = _encoder()
            frames = _frames(rng, mav)
            for i in range(3000):
                data = _junk(rng, frames)
                udp.sendto(data, udp_addr)
                w.write(data)
                if i % 50 == 0:
                    await w.drain()
                    await asyncio.sleep(0.002)
            await w.drain()
            await asyncio.sleep(0.5)
            st = sim.stats
            assert st.malformed > 100 and st.truncated > 100 and st.unknown > 100, st
            assert st.handler_errors == 0, st
            assert all(not t.done() for t in sim.autopilot._tasks)
            # still answers, on UDP at once and on TCP once its stream parser has resynced
            cl = mavutil.mavlink_connection(f"udpout:{udp_addr[0]}:{udp_addr[1]}",
                                            source_system=255, source_component=190)
            cl.mav.command_long_send(1, 1, 31000, 0, 0, 0, 0, 0, 0, 0, 0)
            await asyncio.sleep(0.05)
            ack = cl.recv_match(type="COMMAND_ACK", blocking=False)
            assert ack is not None and ack.result == M.MAV_RESULT_UNSUPPORTED
            cl.close()
            tcp_rx = M.MAVLink(None)
            tcp_rx.robust_parsing = True
            got = None
            for _ in range(20):
                w.write(mav.command_long_encode(1, 1, 31001, 0, 0, 0, 0, 0, 0, 0, 0).pack(mav))
                await w.drain()
                await asyncio.sleep(0.05)
                try:
                    data = await asyncio.wait_for(r.read(65536), 0.05)
                except TimeoutError:
                    continue
                for m in tcp_rx.parse_buffer(data) or []:
                    if m.get_type() == "COMMAND_ACK" and m.command == 31001:
                        got = m
                if got:
                    break
            assert got is not None and got.result == M.MAV_RESULT_UNSUPPORTED
            w.close()
            udp.close()
            assert loop.time() < 30
    run_lockstep(main())


def _nasty() -> list[float]:
    return [NAN, INF, -INF, 1e38, -1e38, 0.0, -1.0, 2989.0, 21196.0, 4.0, 1.0]


def test_every_command_with_nan_inf_and_absurd_params_gets_one_ack():
    async def main():
        rng = random.Random(99)
        world = World(seed=4)
        async with start_sim("arducopter", ["udpin:127.0.0.1:0"], world=world) as sim:
            ap: SimAutopilot = sim.autopilot
            port = sim.address()[1]
            cl = mavutil.mavlink_connection(f"udpout:127.0.0.1:{port}", source_system=255,
                                            source_component=190)
            # not the reboot: a real autopilot that reboots acks, then goes silent (4 s here,
            # tests/sim_bridge/test_battery_swap.py), and the acks of what follows are lost with it
            commands = [*sorted(c for c in ap._command_table()
                                if c != M.MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN),
                        0, 31000, 65535]
            sent = 0
            acks = []

            def drain() -> None:
                # read as we go: absurd SET_MESSAGE_INTERVALs start 400 Hz streams
                while (m := cl.recv_match(blocking=False)) is not None:
                    if m.get_type() == "COMMAND_ACK":
                        acks.append(m)

            for flavor_round in range(2):
                for cmd in commands:
                    for _ in range(12):
                        p = [rng.choice(_nasty()) for _ in range(7)]
                        if flavor_round == 0:
                            cl.mav.command_long_send(1, 1, cmd, rng.randrange(256), *p)
                        else:
                            cl.mav.command_int_send(
                                1, 1, rng.choice((0, 3, 5, 6, 10, 11, 1, 99)), cmd, 0, 0,
                                *p[:4], rng.randrange(-2**31, 2**31), rng.randrange(-2**31, 2**31),
                                p[6])
                        sent += 1
                    await asyncio.sleep(0.01)
                    drain()
            for _ in range(20):
                await asyncio.sleep(0.02)
                drain()
            assert len(acks) == sent
            assert all(a.target_system == 255 and a.target_component == 190 for a in acks)
            assert sim.stats.handler_errors == 0
            st = world.vehicle.state
            assert all(math.isfinite(v) for v in (*st.pos_ned, *st.vel_ned, *st.rpy))
            cl.close()
    run_lockstep(main())


def test_nan_setpoints_params_and_fields_in_flight_change_nothing_dangerous():
    async def main():
        rng = random.Random(7)
        world = World(seed=5)
        async with start_sim("arducopter", ["udpin:127.0.0.1:0"], world=world) as sim:
            ap = sim.autopilot
            loop = asyncio.get_running_loop()
            port = sim.address()[1]
            cl = mavutil.mavlink_connection(f"udpout:127.0.0.1:{port}", source_system=255,
                                            source_component=190)
            cl.mav.heartbeat_send(6, 8, 0, 0, 0)
            await asyncio.sleep(4.0)            # EKF ready
            for cmd, p in ((M.MAV_CMD_DO_SET_MODE, (1, 4)), (M.MAV_CMD_COMPONENT_ARM_DISARM, (1,)),
                           (M.MAV_CMD_NAV_TAKEOFF, (0, 0, 0, 0, 0, 0, 5))):
                cl.mav.command_long_send(1, 1, cmd, 0, *(list(p) + [0] * (7 - len(p))))
                await asyncio.sleep(0.1)
            await asyncio.sleep(8.0)
            hold = world.vehicle.state.pos_ned.copy()
            assert -hold[2] > 4.5 and ap.mode == "GUIDED"
            mav = cl.mav
            for _ in range(400):
                f = [rng.choice(_nasty()) for _ in range(12)]
                mask = rng.randrange(0, 1 << 16)
                frame = rng.choice((1, 7, 8, 9, 0, 3, 5, 6, 11, 21))
                k = rng.randrange(9)
                if k == 0:
                    mav.set_position_target_local_ned_send(0, 1, 1, frame, mask, *f[:11])
                elif k == 1:
                    mav.set_position_target_global_int_send(
                        0, 1, 1, frame, mask, rng.randrange(-2**31, 2**31),
                        rng.randrange(-2**31, 2**31), *f[:9])
                elif k == 2:
                    mav.param_set_send(1, 1, rng.choice((b"WPNAV_SPEED", b"RTL_ALT",
                                                         b"\xff\xfe\x00x", b"", b"A" * 16)),
                                       f[0], rng.randrange(0, 12))
                elif k == 3:
                    mav.param_request_read_send(1, 1, b"\xc3\x28bad", rng.randrange(-5, 32767))
                elif k == 4:
                    mav.mission_request_int_send(1, 1, rng.randrange(65536), rng.randrange(256))
                elif k == 5:
                    mav.request_data_stream_send(1, 1, rng.randrange(256), rng.randrange(65536),
                                                 rng.randrange(2))
                elif k == 6:
                    mav.set_mode_send(1, rng.randrange(256), rng.randrange(2**32))
                elif k == 7:
                    mav.mission_count_send(1, 1, rng.randrange(65536), rng.randrange(256))
                else:
                    mav.command_long_send(1, 1, M.MAV_CMD_SET_MESSAGE_INTERVAL, 0,
                                          rng.choice((0, 30, 33, 65535, -1, NAN)),
                                          rng.choice((NAN, -5, 0, 1e12, -1, 1, 1e3)), 0, 0, 0, 0, 0)
                await asyncio.sleep(0.005)
            await asyncio.sleep(1.0)
            assert sim.stats.handler_errors == 0
            st = world.vehicle.state
            assert all(math.isfinite(v) for v in (*st.pos_ned, *st.vel_ned, *st.rpy))
            assert not st.landed or ap.mode == "LAND"
            # the params the fuzz could hit are still finite
            assert math.isfinite(ap.params["WPNAV_SPEED"]) and math.isfinite(ap.params["RTL_ALT"])
            # ... and it still obeys a sane command afterwards
            mav.command_long_send(1, 1, M.MAV_CMD_DO_SET_MODE, 0, 1, 4, 0, 0, 0, 0, 0)
            await asyncio.sleep(0.2)
            # (this seed leaves it flying in GUIDED: random SET_MODEs hit no valid mode)
            assert ap.armed and not world.vehicle.state.landed and ap.mode == "GUIDED"
            mav.set_position_target_local_ned_send(0, 1, 1, 1, 2552, hold[0], hold[1], -5, 0,
                                                   0, 0, 0, 0, 0, 0, 0)
            await asyncio.sleep(12.0)
            p = world.vehicle.state.pos_ned
            assert math.hypot(p[0] - hold[0], p[1] - hold[1]) < 0.5 and abs(p[2] + 5) < 0.5
            assert loop.time() < 60
            cl.close()
    run_lockstep(main())


def test_messages_for_other_systems_are_counted_and_ignored():
    async def main():
        world = World(seed=6)
        async with start_sim("px4", ["udpin:127.0.0.1:0"], world=world) as sim:
            port = sim.address()[1]
            cl = mavutil.mavlink_connection(f"udpout:127.0.0.1:{port}", source_system=255,
                                            source_component=190)
            await asyncio.sleep(4.0)
            for ts, tc in ((2, 1), (7, 0), (1, 2), (1, 100), (255, 1)):
                cl.mav.command_long_send(ts, tc, M.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0,
                                         0, 0)
                cl.mav.param_set_send(ts, tc, b"MIS_TAKEOFF_ALT", 50.0, M.MAV_PARAM_TYPE_REAL32)
                cl.mav.set_position_target_local_ned_send(0, ts, tc, 1, 2552, 5, 5, -5, 0, 0, 0,
                                                          0, 0, 0, 0, 0)
            await asyncio.sleep(0.5)
            while (m := cl.recv_match(blocking=False)) is not None:
                assert m.get_type() not in ("COMMAND_ACK", "PARAM_VALUE"), m
            assert sim.stats.not_for_us == 15
            assert not sim.autopilot.armed and sim.autopilot.params["MIS_TAKEOFF_ALT"] == 2.5
            # a ping reply meant for someone else (non-zero target) is not answered either
            cl.mav.ping_send(1, 1, 9, 9)
            await asyncio.sleep(0.2)
            assert cl.recv_match(type="PING", blocking=False) is None
            cl.close()
    run_lockstep(main())
