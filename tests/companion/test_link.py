"""companion.link against real pymavlink peers on loopback (UDP, TCP, a pty as serial port).

Most tests run on the lockstep virtual-time loop (sim_bridge.clock.run_lockstep): the peer is a
real ``mavutil.mavlink_connection`` whose socket is read through the same loop, so seconds of
heartbeats and timeouts take milliseconds and the timing is exact.
"""

from __future__ import annotations

import asyncio
import math
import os
import subprocess
import sys
from pathlib import Path

import pytest

os.environ.setdefault("MAVLINK20", "1")
import itertools

from companion.link import (
    INT32_UNUSED,
    CommandCancelled,
    CommandDenied,
    CommandFailed,
    CommandTemporarilyRejected,
    CommandTimeout,
    CommandUnsupported,
    CommandWrongMessage,
    LinkClosedError,
    LinkState,
    LinkUrlError,
    MavLink,
    MessageTimeout,
    NotConnectedError,
    SigningKeyError,
    load_signing_key,
    mavlink2,
    parse_url,
    read_tlog,
)
from helpers.link_peer import KEY, Peer, connected_pair, lockstep, open_pair
from mission.errors import PanelsweepError


# ------------------------------------------------------------------------------------------
# URLs
# ------------------------------------------------------------------------------------------
@pytest.mark.parametrize("url, scheme, host, port", [
    ("serial:///dev/serial0:921600", "serial", "/dev/serial0", 921600),
    ("serial:/dev/ttyUSB0:57600", "serial", "/dev/ttyUSB0", 57600),
    ("serial:///dev/ttyACM0", "serial", "/dev/ttyACM0", 57600),
    ("/dev/ttyAMA0,115200", "serial", "/dev/ttyAMA0", 115200),
    ("udpin://0.0.0.0:14550", "udpin", "0.0.0.0", 14550),
    ("udpin://:14540", "udpin", "127.0.0.1", 14540),
    ("udp://:14540", "udpin", "127.0.0.1", 14540),
    ("udpin:127.0.0.1:14550", "udpin", "127.0.0.1", 14550),
    ("udpout://192.168.1.10:14550", "udpout", "192.168.1.10", 14550),
    ("UDPOUT://localhost:14551/", "udpout", "localhost", 14551),
    ("tcp://127.0.0.1:5760", "tcp", "127.0.0.1", 5760),
    ("tcpin://0.0.0.0:5760", "tcpin", "0.0.0.0", 5760),
    ("udpout://[::1]:14550", "udpout", "::1", 14550),
])
def test_parse_url_accepts_operator_urls(url, scheme, host, port):
    u = parse_url(url)
    assert (u.scheme, u.host, u.port, u.url) == (scheme, host, port, url)


@pytest.mark.parametrize("url, fragment", [
    ("", "empty URL"),
    ("14550", "missing scheme"),
    ("http://host:80", "unknown scheme 'http'"),
    ("udpin://0.0.0.0", "missing port"),
    ("udpin://0.0.0.0:abc", "port 'abc' is not an integer"),
    ("udpin://0.0.0.0:70000", "port 70000 is outside 1..65535"),
    ("udpout://:14550", "udpout needs a host"),
    ("tcp://:5760", "tcp needs a host"),
    ("udpout://127.0.0.1:0", "needs a port in 1..65535"),
    ("udpout://::1:14550", "IPv6 hosts as [addr]:port"),
    ("serial://", "without a device path"),
    ("serial://ttyS0:57600", "must be an absolute path"),
    ("serial:///dev/serial0:fast", "baud rate 'fast' is not an integer"),
    ("serial:///dev/serial0:12345", "baud rate 12345 is not supported"),
])
def test_parse_url_rejects_bad_urls_with_reason(url, fragment):
    with pytest.raises(LinkUrlError) as ei:
        parse_url(url)
    msg = str(ei.value)
    assert fragment in msg
    assert repr(url) in msg  # names the URL
    assert isinstance(ei.value, PanelsweepError)  # the CLI prints it as one line, exit 2


def test_bad_link_options_are_refused():
    with pytest.raises(PanelsweepError, match="component_id = 0"):
        MavLink("udpin://:14550", component_id=0)
    with pytest.raises(PanelsweepError, match="unsigned_policy"):
        MavLink("udpin://:14550", unsigned_policy="maybe")


# ------------------------------------------------------------------------------------------
# heartbeat, link lost / regained
# ------------------------------------------------------------------------------------------
@lockstep
async def test_companion_heartbeat_is_a_1hz_onboard_computer():
    link, peer = await connected_pair()
    start = len(peer.received)
    t0 = asyncio.get_running_loop().time()
    await asyncio.sleep(10.0)
    hbs = [m for m in peer.received[start:] if m.get_type() == "HEARTBEAT"]
    assert len(hbs) in (9, 10), len(hbs)  # 1 Hz over 10 s
    gaps = [b._rx_t - a._rx_t for a, b in itertools.pairwise(hbs)]
    assert gaps == pytest.approx([1.0] * len(gaps), abs=1e-3)
    hb = hbs[-1]
    assert hb.get_srcSystem() == 1
    assert hb.get_srcComponent() == mavlink2.MAV_COMP_ID_ONBOARD_COMPUTER == 191
    assert hb.type == mavlink2.MAV_TYPE_ONBOARD_CONTROLLER
    assert hb.autopilot == mavlink2.MAV_AUTOPILOT_INVALID
    assert hb.get_header().mlen > 0 and hb.get_msgbuf()[0] == 0xFD  # MAVLink 2 frame
    assert asyncio.get_running_loop().time() - t0 == pytest.approx(10.0, abs=1e-3)
    assert link.target_system == 1 and link.autopilot.heartbeats >= 10
    peer.close()
    await link.close()


@lockstep
async def test_link_lost_after_timeout_and_regained():
    loop = asyncio.get_running_loop()
    link, peer = await open_pair(heartbeat_timeout_s=2.5)
    events = link.subscribe_link_events()
    seen_cb = []
    link.on_link_change(seen_cb.append)
    peer.start_heartbeats(1.0)
    ev = await events.get(2.0)
    assert ev.state is LinkState.CONNECTED and link.is_connected
    t_stop = loop.time()
    peer.stop_heartbeats()  # last heartbeat was sent at or before t_stop
    ev = await events.get(10.0)
    assert ev.state is LinkState.LOST
    assert link.link_lost.is_set() and not link.is_connected
    # declared 2.5 s after the last heartbeat, not earlier, and promptly
    assert 2.5 <= ev.silence_s <= 2.51
    assert loop.time() - t_stop <= 2.51
    await asyncio.sleep(5.0)
    assert link.link_lost.is_set()  # still lost, and not announced twice
    assert events.qsize() == 0
    peer.start_heartbeats(1.0)
    ev = await events.get(2.0)
    assert ev.state is LinkState.REGAINED and ev.silence_s > 7.0
    assert not link.link_lost.is_set() and link.is_connected
    assert [e.state for e in seen_cb] == [LinkState.CONNECTED, LinkState.LOST, LinkState.REGAINED]
    peer.close()
    await link.close()


@lockstep
async def test_heartbeats_of_other_components_do_not_keep_the_link_alive():
    link, peer = await open_pair(heartbeat_timeout_s=1.0)
    gcs = Peer(f"udpout:127.0.0.1:{link.local_address[1]}", system=255, component=190)
    peer.heartbeat()
    await link.wait_connected(1.0)

    async def gcs_beats():
        while True:
            gcs.mav.heartbeat_send(mavlink2.MAV_TYPE_GCS, mavlink2.MAV_AUTOPILOT_INVALID, 0, 0, 0)
            await asyncio.sleep(0.2)
    t = asyncio.get_running_loop().create_task(gcs_beats())
    await asyncio.wait_for(link.link_lost.wait(), 3.0)
    assert link.target_system == 1
    t.cancel()
    gcs.close()
    peer.close()
    await link.close()


# ------------------------------------------------------------------------------------------
# commands
# ------------------------------------------------------------------------------------------
@lockstep
async def test_command_long_accepted_with_nan_for_unused_params():
    link, peer = await connected_pair()
    peer.auto_ack[mavlink2.MAV_CMD_COMPONENT_ARM_DISARM] = mavlink2.MAV_RESULT_ACCEPTED
    ack = await link.command_long(mavlink2.MAV_CMD_COMPONENT_ARM_DISARM, [1, 0])
    assert ack.result == mavlink2.MAV_RESULT_ACCEPTED and ack.attempts == 1
    cmd = peer.of_type("COMMAND_LONG")[-1]
    assert (cmd.target_system, cmd.target_component) == (1, 1)
    assert (cmd.get_srcSystem(), cmd.get_srcComponent()) == (1, 191)
    assert cmd.param1 == 1.0 and cmd.param2 == 0.0
    assert all(math.isnan(getattr(cmd, f"param{i}")) for i in range(3, 8))
    peer.close()
    await link.close()


@lockstep
async def test_command_retries_with_confirmation_then_succeeds():
    loop = asyncio.get_running_loop()
    link, peer = await connected_pair(command_timeout_s=0.5, command_retries=3)
    n0 = len(peer.of_type("COMMAND_LONG"))
    t0 = loop.time()
    task = loop.create_task(link.command_long(mavlink2.MAV_CMD_NAV_LAND))
    first = await peer.wait("COMMAND_LONG", 1.0)  # dropped: no ack
    second = await peer.wait("COMMAND_LONG", 1.0,
                             cond=lambda m: m.confirmation == 1)
    peer.ack(second, mavlink2.MAV_RESULT_ACCEPTED)
    ack = await task
    assert (first.confirmation, second.confirmation) == (0, 1)
    assert ack.attempts == 2
    assert ack.rtt_s == pytest.approx(0.5, abs=0.01) and loop.time() - t0 < 0.6
    assert len(peer.of_type("COMMAND_LONG")) - n0 == 2
    peer.close()
    await link.close()


@lockstep
async def test_command_timeout_after_all_retries():
    loop = asyncio.get_running_loop()
    link, peer = await connected_pair(command_timeout_s=0.4, command_retries=2)
    n0 = len(peer.of_type("COMMAND_LONG"))
    t0 = loop.time()
    with pytest.raises(CommandTimeout) as ei:
        await link.command_long(mavlink2.MAV_CMD_NAV_TAKEOFF, [None] * 6 + [5.0])
    assert ei.value.attempts == 3 and ei.value.result is None
    assert "MAV_CMD_NAV_TAKEOFF" in str(ei.value)
    assert isinstance(ei.value, TimeoutError)
    assert loop.time() - t0 == pytest.approx(1.2, abs=0.01)
    confirmations = [m.confirmation for m in peer.of_type("COMMAND_LONG")[n0:]]
    assert confirmations == [0, 1, 2]
    peer.close()
    await link.close()


@pytest.mark.parametrize("result, exc", [
    (mavlink2.MAV_RESULT_DENIED, CommandDenied),
    (mavlink2.MAV_RESULT_UNSUPPORTED, CommandUnsupported),
    (mavlink2.MAV_RESULT_TEMPORARILY_REJECTED, CommandTemporarilyRejected),
    (mavlink2.MAV_RESULT_FAILED, CommandFailed),
    (6, CommandCancelled),
    (mavlink2.MAV_RESULT_COMMAND_INT_ONLY, CommandWrongMessage),
    (42, CommandFailed),  # unknown result value: a failure, not a crash
])
def test_command_results_become_typed_errors(result, exc):
    @lockstep
    async def body():
        link, peer = await connected_pair()
        peer.auto_ack[mavlink2.MAV_CMD_DO_SET_MODE] = result
        with pytest.raises(exc) as ei:
            await link.command_long(mavlink2.MAV_CMD_DO_SET_MODE, [1, 4])
        assert ei.value.result == result and ei.value.attempts == 1  # no retry after a NACK
        assert ei.value.command == mavlink2.MAV_CMD_DO_SET_MODE
        assert len([m for m in peer.of_type("COMMAND_LONG")
                    if m.command == mavlink2.MAV_CMD_DO_SET_MODE]) == 1
        peer.close()
        await link.close()
    body()


@lockstep
async def test_command_in_progress_then_accepted_without_resend():
    loop = asyncio.get_running_loop()
    link, peer = await connected_pair(command_timeout_s=0.3, command_retries=3)
    progress = []
    task = loop.create_task(link.command_long(mavlink2.MAV_CMD_PREFLIGHT_CALIBRATION, [1],
                                              progress=progress.append))
    cmd = await peer.wait("COMMAND_LONG", 1.0)
    for pct in (10, 60):
        peer.ack(cmd, mavlink2.MAV_RESULT_IN_PROGRESS, pct)
        await asyncio.sleep(1.0)  # far beyond the per-attempt timeout
    peer.ack(cmd, mavlink2.MAV_RESULT_ACCEPTED, 100)
    ack = await task
    assert progress == [10, 60] and ack.attempts == 1
    assert len(peer.of_type("COMMAND_LONG")) == 1
    peer.close()
    await link.close()


@lockstep
async def test_ack_from_wrong_component_or_command_is_ignored():
    link, peer = await connected_pair(command_timeout_s=0.2, command_retries=1)
    task = asyncio.get_running_loop().create_task(
        link.command_long(mavlink2.MAV_CMD_COMPONENT_ARM_DISARM, [1]))
    cmd = await peer.wait("COMMAND_LONG", 1.0)
    peer.ack(cmd, mavlink2.MAV_RESULT_ACCEPTED, src_component=154)  # a gimbal, not the autopilot
    peer.mav.command_ack_send(mavlink2.MAV_CMD_NAV_LAND, 0, 0, 0, 1, 191)  # other command
    with pytest.raises(CommandTimeout):
        await task
    peer.close()
    await link.close()


@lockstep
async def test_command_int_uses_int32_max_for_unused_xy():
    link, peer = await connected_pair()
    task = asyncio.get_running_loop().create_task(
        link.command_int(mavlink2.MAV_CMD_DO_REPOSITION, [-1, 1, None, 0.5], z=20.0,
                         frame=mavlink2.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT))
    cmd = await peer.wait("COMMAND_INT", 1.0)
    peer.mav.command_ack_send(cmd.command, 0, 0, 0, 1, 191)
    ack = await task
    assert ack.result == 0
    assert cmd.x == INT32_UNUSED and cmd.y == INT32_UNUSED and cmd.z == 20.0
    assert math.isnan(cmd.param3) and cmd.param4 == 0.5
    assert cmd.frame == mavlink2.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT
    peer.close()
    await link.close()


@lockstep
async def test_command_before_any_heartbeat_has_no_target():
    link = await MavLink.connect("udpin://127.0.0.1:0")
    with pytest.raises(NotConnectedError):
        await link.command_long(mavlink2.MAV_CMD_NAV_LAND)
    with pytest.raises(MessageTimeout):
        await link.wait_connected(1.0)
    await link.close()


@lockstep
async def test_commands_to_the_companion_are_acked():
    link, peer = await connected_pair()
    # unknown command addressed to us: UNSUPPORTED, not silence
    peer.mav.command_long_send(1, 191, mavlink2.MAV_CMD_DO_SET_SERVO, 0, 1, 1500, 0, 0, 0, 0, 0)
    ack = await peer.wait("COMMAND_ACK", 1.0)
    assert ack.command == mavlink2.MAV_CMD_DO_SET_SERVO
    assert ack.result == mavlink2.MAV_RESULT_UNSUPPORTED
    assert (ack.target_system, ack.target_component) == (1, 1)
    # REQUEST_MESSAGE(HEARTBEAT): accepted, then the message
    n = len(peer.received)
    peer.mav.command_long_send(1, 191, mavlink2.MAV_CMD_REQUEST_MESSAGE, 0, 0, 0, 0, 0, 0, 0, 0)
    ack = await peer.wait("COMMAND_ACK", 0.1, start=n)
    assert ack.result == mavlink2.MAV_RESULT_ACCEPTED
    hb = await peer.wait("HEARTBEAT", 0.1, start=n)
    assert hb.get_srcComponent() == 191
    # a handler registered by the service
    seen = []

    async def handler(msg):
        seen.append(msg.param1)
        return mavlink2.MAV_RESULT_ACCEPTED
    link.register_command_handler(mavlink2.MAV_CMD_DO_PAUSE_CONTINUE, handler)
    n = len(peer.received)
    peer.mav.command_long_send(1, 191, mavlink2.MAV_CMD_DO_PAUSE_CONTINUE, 0, 0, 0, 0, 0, 0, 0, 0)
    ack = await peer.wait("COMMAND_ACK", 0.5, start=n)
    assert ack.result == 0 and seen == [0.0]
    peer.close()
    await link.close()


# ------------------------------------------------------------------------------------------
# robustness, subscriptions
# ------------------------------------------------------------------------------------------
@lockstep
async def test_malformed_and_unknown_bytes_are_counted_not_fatal():
    link, peer = await connected_pair()
    sock = peer.conn.port
    addr = ("127.0.0.1", link.local_address[1])
    good = peer.mav.attitude_encode(1, 0.1, 0.2, 0.3, 0, 0, 0).pack(peer.mav)
    bad_crc = bytearray(good)
    bad_crc[-1] ^= 0xFF
    unknown = bytearray(good)
    unknown[7:10] = (60000).to_bytes(3, "little")  # message id not in the dialect
    garbage = bytes([0x00, 0x13, 0x37, 0xFE, 0x02]) + os.urandom(200).replace(b"\xfd", b"\x00")
    truncated = good[:9]
    with link.subscribe("ATTITUDE") as sub:
        for blob in (garbage, bytes(bad_crc), truncated, bytes(unknown), os.urandom(64)):
            sock.sendto(blob, addr)
        await asyncio.sleep(0.01)
        sock.sendto(good, addr)
        att = await sub.get(1.0)
    assert att.pitch == pytest.approx(0.2)
    assert link.stats.bad_data >= 2
    assert link.stats.unknown_msgs + link.stats.bad_data >= 3
    # the link still works both ways
    peer.auto_ack[mavlink2.MAV_CMD_NAV_LAND] = 0
    assert (await link.command_long(mavlink2.MAV_CMD_NAV_LAND)).result == 0
    peer.close()
    await link.close()


@lockstep
async def test_unknown_message_id_is_counted():
    link, peer = await connected_pair()
    good = peer.mav.attitude_encode(1, 0.1, 0.2, 0.3, 0, 0, 0).pack(peer.mav)
    # a valid frame of an id outside the dialect: rebuild with a correct CRC for id 60000
    hdr = bytearray(good[:10])
    hdr[7:10] = (60000).to_bytes(3, "little")
    from pymavlink.generator.mavcrc import x25crc
    payload = good[10:-2]
    crc = x25crc(bytes(hdr[1:]) + payload)  # unknown id: pymavlink cannot check crc_extra
    frame = bytes(hdr) + payload + crc.crc.to_bytes(2, "little")
    peer.conn.port.sendto(frame, ("127.0.0.1", link.local_address[1]))
    await asyncio.sleep(0.01)
    assert link.stats.unknown_msgs == 1
    peer.close()
    await link.close()


@lockstep
async def test_subscriptions_filter_bound_and_iterate():
    link, peer = await connected_pair()
    att = link.subscribe("ATTITUDE", lambda m: m.pitch > 0, maxsize=3)
    both = link.subscribe(["ATTITUDE", "VFR_HUD"])
    everything = link.subscribe(maxsize=1000)
    with pytest.raises(PanelsweepError, match="NOT_A_MESSAGE"):
        link.subscribe("NOT_A_MESSAGE")
    for i in range(10):
        peer.mav.attitude_send(i, 0, (-1) ** i * (i + 1) * 0.01, 0, 0, 0, 0)
    peer.mav.vfr_hud_send(1, 2, 3, 4, 5, 6)
    await asyncio.sleep(0.01)
    # positive pitch at even i: 0, 2, 4, 6, 8 -> the oldest two dropped
    got = [att.get_nowait().time_boot_ms for _ in range(3)]
    assert got == [4, 6, 8] and att.dropped == 2 and att.get_nowait() is None
    assert link.stats.queue_overflows >= 2
    types = []
    while (m := both.get_nowait()) is not None:
        types.append(m.get_type())
    assert types == ["ATTITUDE"] * 10 + ["VFR_HUD"]
    assert everything.qsize() >= 11
    assert link.messages["VFR_HUD"].alt == 5  # last message of each type is cached

    async def consume():
        return [m.time_boot_ms async for m in att]
    task = asyncio.get_running_loop().create_task(consume())
    peer.mav.attitude_send(100, 0, 0.5, 0, 0, 0, 0)
    await asyncio.sleep(0.01)
    att.close()
    assert await task == [100]  # closing ends the iteration
    with pytest.raises(MessageTimeout):
        await link.recv_match("GPS_RAW_INT", timeout=0.5)
    peer.mav.gps_raw_int_send(0, 3, 0, 0, 0, 0, 0, 0, 0, 9)

    async def later():
        await asyncio.sleep(0.1)
        peer.mav.gps_raw_int_send(0, 3, 0, 0, 0, 0, 0, 0, 0, 12)
    asyncio.get_running_loop().create_task(later())
    m = await link.recv_match("GPS_RAW_INT", 1.0, lambda m: m.satellites_visible > 10,
                              src_system=1, src_component=1)
    assert m.satellites_visible == 12
    await link.close()
    assert (await both.get(1.0)).time_boot_ms == 100  # what was queued is still delivered
    with pytest.raises(LinkClosedError):
        await both.get(1.0)
    with pytest.raises(LinkClosedError):
        link.send(link.mav.heartbeat_encode(0, 0, 0, 0, 0))
    peer.close()


# ------------------------------------------------------------------------------------------
# tlog
# ------------------------------------------------------------------------------------------
def test_tlog_is_readable_by_pymavlink_and_mavlogdump(tmp_path: Path):
    tlog = tmp_path / "flight.tlog"

    @lockstep
    async def body():
        link, peer = await connected_pair(tlog=tlog)
        for i in range(5):
            peer.mav.attitude_send(i, 0.0, 0.01 * i, 0.0, 0, 0, 0)
        peer.auto_ack[mavlink2.MAV_CMD_NAV_LAND] = 0
        await link.command_long(mavlink2.MAV_CMD_NAV_LAND)
        await asyncio.sleep(3.0)
        peer.close()
        await link.close()
        return link.tlog.frames, asyncio.get_running_loop().time()
    frames, t_end = body()

    msgs = read_tlog(tlog)
    assert len(msgs) == frames
    types = [m.get_type() for m in msgs]
    assert types.count("ATTITUDE") == 5
    assert "COMMAND_LONG" in types and "COMMAND_ACK" in types
    ours = [m for m in msgs if m.get_type() == "HEARTBEAT" and m.get_srcComponent() == 191]
    theirs = [m for m in msgs if m.get_type() == "HEARTBEAT" and m.get_srcComponent() == 1]
    assert len(ours) >= 3 and len(theirs) >= 3  # both directions are logged
    stamps = [m._timestamp for m in msgs]
    assert stamps == sorted(stamps)
    # stamped with the (virtual) loop time: the whole session took t_end loop seconds
    assert stamps[-1] - stamps[0] == pytest.approx(t_end, abs=0.01)
    dump = subprocess.run(
        [sys.executable, str(Path(sys.executable).parent / "mavlogdump.py"), "--types",
         "ATTITUDE,COMMAND_ACK", str(tlog)], capture_output=True, text=True, timeout=60)
    assert dump.returncode == 0, dump.stderr
    lines = [ln for ln in dump.stdout.splitlines() if ln.strip()]
    assert sum("ATTITUDE" in ln for ln in lines) == 5
    assert any("COMMAND_ACK" in ln and "command : 21" in ln for ln in lines)


# ------------------------------------------------------------------------------------------
# signing
# ------------------------------------------------------------------------------------------
def test_signing_key_file_formats(tmp_path: Path):
    raw = tmp_path / "raw.key"
    raw.write_bytes(KEY)
    hexf = tmp_path / "hex.key"
    hexf.write_text(KEY.hex() + "\n")
    assert load_signing_key(raw) == KEY == load_signing_key(hexf)
    short = tmp_path / "short.key"
    short.write_bytes(b"secret")
    with pytest.raises(SigningKeyError, match=r"short\.key.*32 raw bytes or 64 hex"):
        load_signing_key(short)
    with pytest.raises(SigningKeyError, match="cannot read"):
        load_signing_key(tmp_path / "missing.key")


@lockstep
async def test_signing_refuses_unsigned_commands_and_accepts_signed(tmp_path_factory=None):
    import tempfile
    with tempfile.TemporaryDirectory() as d:
        keyfile = Path(d) / "link.key"
        keyfile.write_bytes(KEY)
        link, signed = await open_pair(signing_key=keyfile, peer_key=KEY)
    signed.start_heartbeats()
    await link.wait_connected(2.0)
    hb = await signed.wait("HEARTBEAT", 2.0)
    assert hb.get_signed()  # our frames are signed
    port = link.local_address[1]

    # a signed peer's command is executed and acked
    n = len(signed.received)
    signed.mav.command_long_send(1, 191, mavlink2.MAV_CMD_REQUEST_MESSAGE, 0, 0, 0, 0, 0, 0, 0, 0)
    ack = await signed.wait("COMMAND_ACK", 0.5, start=n)
    assert ack.result == mavlink2.MAV_RESULT_ACCEPTED and ack.get_signed()

    # an unsigned peer (e.g. a GCS without the key): refused, counted, never answered
    unsigned = Peer(f"udpout:127.0.0.1:{port}", system=255, component=190)
    rejected0 = link.stats.rejected_unsigned + link.stats.foreign_datagrams
    unsigned.mav.command_long_send(1, 191, mavlink2.MAV_CMD_REQUEST_MESSAGE, 0, 0, 0, 0, 0, 0, 0,
                                   0)
    unsigned.mav.command_long_send(1, 191, mavlink2.MAV_CMD_DO_SET_SERVO, 0, 1, 1, 0, 0, 0, 0, 0)
    # a peer signing with the wrong key is refused too
    wrong = Peer(f"udpout:127.0.0.1:{port}", system=254, component=190, key=bytes(32))
    wrong.mav.command_long_send(1, 191, mavlink2.MAV_CMD_DO_SET_SERVO, 0, 1, 1, 0, 0, 0, 0, 0)
    await asyncio.sleep(1.0)
    assert unsigned.of_type("COMMAND_ACK") == [] and wrong.of_type("COMMAND_ACK") == []
    # the link locked onto the signed peer's autopilot heartbeat: the others' datagrams come
    # from other addresses and are dropped before parsing (issue 13), so they are counted there
    assert link.stats.rejected_unsigned + link.stats.foreign_datagrams - rejected0 == 3
    # and the unsigned sender did not steal the reply address
    n = len(signed.received)
    await signed.wait("HEARTBEAT", 1.5, start=n)
    for p in (unsigned, wrong, signed):
        p.close()
    await link.close()


@lockstep
async def test_unsigned_policy_commands_accepts_unsigned_telemetry_only():
    link, peer = await open_pair(signing_key=KEY, unsigned_policy="commands")
    peer.heartbeat()
    await link.wait_connected(1.0)  # unsigned HEARTBEAT accepted under this policy
    peer.mav.command_long_send(1, 191, mavlink2.MAV_CMD_DO_SET_SERVO, 0, 1, 1, 0, 0, 0, 0, 0)
    await asyncio.sleep(0.5)
    assert peer.of_type("COMMAND_ACK") == [] and link.stats.rejected_unsigned == 1
    peer.close()
    await link.close()


# ------------------------------------------------------------------------------------------
# other transports: TCP client, serial (a pty)
# ------------------------------------------------------------------------------------------
@lockstep
async def test_tcp_client_transport_and_reconnect():
    import socket as _s
    srv = _s.socket()
    srv.bind(("127.0.0.1", 0))
    port = srv.getsockname()[1]
    srv.close()
    peer = Peer(f"tcpin:127.0.0.1:{port}")
    link = await MavLink.connect(f"tcp://127.0.0.1:{port}", heartbeat_timeout_s=1.0)
    peer.start_heartbeats()
    await link.wait_connected(2.0)
    hb = await peer.wait("HEARTBEAT", 2.0, cond=lambda m: m.get_srcComponent() == 191)
    assert hb.type == mavlink2.MAV_TYPE_ONBOARD_CONTROLLER
    peer.auto_ack[mavlink2.MAV_CMD_NAV_LAND] = 0
    assert (await link.command_long(mavlink2.MAV_CMD_NAV_LAND)).result == 0
    # the autopilot end goes away and comes back: lost, then regained after a reconnect
    peer.close()
    await asyncio.wait_for(link.link_lost.wait(), 3.0)
    peer2 = Peer(f"tcpin:127.0.0.1:{port}")
    peer2.start_heartbeats()
    await asyncio.wait_for(link.connected.wait(), 10.0)
    assert link.stats.reconnects >= 1
    peer2.close()
    await link.close()


async def test_serial_transport_on_a_pty():
    import termios
    master, slave = os.openpty()
    path = os.ttyname(slave)
    link = await MavLink.connect(f"serial://{path}:921600", heartbeat_rate_hz=20)
    try:
        attrs = termios.tcgetattr(slave)
        assert attrs[4] == termios.B921600 and not attrs[3] & termios.ICANON  # raw at 921600
        ap = mavlink2.MAVLink(None, srcSystem=1, srcComponent=1)
        frame = ap.heartbeat_encode(2, 3, 0, 4, 3).pack(ap)
        os.write(master, frame)
        await link.wait_connected(2.0)
        assert link.autopilot.last_heartbeat.custom_mode == 4
        # our heartbeat comes out of the port as a valid MAVLink 2 frame
        rx = mavlink2.MAVLink(None)
        loop = asyncio.get_running_loop()
        got = asyncio.Event()
        msgs = []

        def readable():
            for m in rx.parse_buffer(os.read(master, 4096)) or []:
                msgs.append(m)
                got.set()
        loop.add_reader(master, readable)
        await asyncio.wait_for(got.wait(), 2.0)
        loop.remove_reader(master)
        assert msgs[0].get_type() == "HEARTBEAT" and msgs[0].get_srcComponent() == 191
    finally:
        await link.close()
        os.close(master)
        os.close(slave)


async def test_serial_open_errors_are_clear(tmp_path: Path):
    with pytest.raises(PanelsweepError, match="cannot open /dev/does-not-exist"):
        await MavLink.connect("serial:///dev/does-not-exist:57600")
    f = tmp_path / "notatty"
    f.write_bytes(b"")
    with pytest.raises(PanelsweepError, match="is not a serial port"):
        await MavLink.connect(f"serial://{f}:57600")


# ------------------------------------------------------------------------------------------
# telemetry to the ground station (companion.telemetry), received by a pymavlink GCS
# ------------------------------------------------------------------------------------------
def test_statustext_chunking():
    from companion.telemetry import chunk_statustext, phase_text
    assert chunk_statustext("panel A3 stroke 4/8") == [b"panel A3 stroke 4/8"]
    assert phase_text("A3", 4, 8) == "panel A3 stroke 4/8"
    assert phase_text("B1", phase="approach") == "panel B1 approach"
    text = "x" * 120
    assert [len(c) for c in chunk_statustext(text)] == [50, 50, 20]
    assert [len(c) for c in chunk_statustext("y" * 100)] == [50, 50, 0]  # terminator chunk
    assert [len(c) for c in chunk_statustext("z" * 50)] == [50]  # fits one frame
    utf = "é" * 40  # 80 bytes, 2 per character
    chunks = chunk_statustext(utf)
    assert all(len(c) <= 50 for c in chunks)
    assert "".join(c.decode("utf-8") for c in chunks) == utf  # never split inside a char


@lockstep
async def test_ground_station_statustext_named_values_and_onboard_status():
    from companion.telemetry import GroundStation
    link, peer = await connected_pair()
    gcs = GroundStation(link, values_hz=4.0, status_hz=1.0)
    n = len(peer.received)
    assert gcs.phase("A3", 4, 8) == "panel A3 stroke 4/8"
    long = ("Supervisor: slider jam on panel A3 stroke 4/8; stopping the slider, stowing "
            "the arm and skipping the panel")
    assert gcs.statustext(long, mavlink2.MAV_SEVERITY_CRITICAL) == 3
    await asyncio.sleep(0.05)
    texts = [m for m in peer.received[n:] if m.get_type() == "STATUSTEXT"]
    assert texts[0].text == "panel A3 stroke 4/8" and texts[0].id == 0
    assert texts[0].severity == mavlink2.MAV_SEVERITY_INFO
    chunks = texts[1:]
    assert [c.chunk_seq for c in chunks] == [0, 1, 2]
    assert len({c.id for c in chunks}) == 1 and chunks[0].id != 0
    assert all(c.severity == mavlink2.MAV_SEVERITY_CRITICAL for c in chunks)
    assert "".join(c.text for c in chunks) == long
    with pytest.raises(ValueError, match="severity"):
        gcs.statustext("x", 9)

    gcs.named_value("ps_slider", 0.012)
    gcs.named_value("ps_cog_x", -0.003)
    with pytest.raises(ValueError, match=r"1\.\.10"):
        gcs.named_value("much_too_long_name", 1.0)
    n = len(peer.received)
    gcs.start()
    for i in range(20):  # the service updates at 10x the send rate: only the latest is sent
        gcs.named_value("ps_pitch_e", 0.001 * i)
        await asyncio.sleep(0.1)
    await gcs.close()
    nv = [m for m in peer.received[n:] if m.get_type() == "NAMED_VALUE_FLOAT"]
    names = [m.name for m in nv]
    assert 8 <= names.count("ps_slider") <= 9  # 4 Hz over 2 s
    assert names.count("ps_pitch_e") == names.count("ps_slider")
    assert [m.value for m in nv if m.name == "ps_cog_x"][-1] == pytest.approx(-0.003)
    assert [m.value for m in nv if m.name == "ps_pitch_e"][-1] == pytest.approx(0.019, abs=2e-3)

    st = [m for m in peer.received[n:] if m.get_type() == "ONBOARD_COMPUTER_STATUS"]
    assert 2 <= len(st) <= 3  # 1 Hz
    s = st[-1]
    assert s.get_srcComponent() == 191
    meminfo = dict(ln.split(":", 1) for ln in Path("/proc/meminfo").read_text().splitlines())
    assert s.ram_total == int(meminfo["MemTotal"].split()[0]) // 1024
    assert 0 < s.ram_usage < s.ram_total
    uptime = float(Path("/proc/uptime").read_text().split()[0])
    assert abs(s.uptime / 1000 - uptime) < 60
    ncpu = min(os.cpu_count() or 1, 8)
    assert all(0 <= c <= 100 for c in s.cpu_cores[:ncpu])
    assert list(s.cpu_cores[ncpu:]) == [255] * (8 - ncpu)  # unused per the spec
    vfs = os.statvfs("/")
    assert s.storage_total[0] == vfs.f_blocks * vfs.f_frsize // 2**20
    assert list(s.fan_speed) == [32767] * 4
    # and on request
    n = len(peer.received)
    peer.mav.command_long_send(1, 191, mavlink2.MAV_CMD_REQUEST_MESSAGE, 0,
                               mavlink2.MAVLINK_MSG_ID_ONBOARD_COMPUTER_STATUS, 0, 0, 0, 0, 0, 0)
    ack = await peer.wait("COMMAND_ACK", 0.5, start=n)
    assert ack.result == mavlink2.MAV_RESULT_ACCEPTED
    await peer.wait("ONBOARD_COMPUTER_STATUS", 0.5, start=n)
    peer.close()
    await link.close()


def test_read_system_parses_proc_and_cpu_deltas(tmp_path: Path):
    from companion.telemetry import _CpuMeter, read_system
    proc = tmp_path / "proc"
    proc.mkdir()
    (proc / "uptime").write_text("12345.67 999.0\n")
    (proc / "meminfo").write_text("MemTotal:  1024000 kB\nMemFree: 100 kB\n"
                                  "MemAvailable:  512000 kB\n")
    stat = proc / "stat"
    # cpu lines: user nice system idle iowait irq softirq
    stat.write_text("cpu  10 0 10 80 0 0 0\ncpu0 5 0 5 40 0 0 0\ncpu1 5 0 5 40 0 0 0\n")
    thermal = tmp_path / "sys" / "class" / "thermal" / "thermal_zone0"
    thermal.mkdir(parents=True)
    (thermal / "temp").write_text("48312\n")
    cpu = _CpuMeter(proc)
    first = read_system(proc, tmp_path / "sys", cpu=cpu)
    assert first.cpu_percent == (0.0, 0.0)  # no delta yet
    # core 0: +75 busy of +100; core 1: +0 busy of +100
    stat.write_text("cpu  95 0 10 180 0 0 0\ncpu0 80 0 5 65 0 0 0\ncpu1 5 0 5 140 0 0 0\n")
    s = read_system(proc, tmp_path / "sys", cpu=cpu)
    assert s.cpu_percent == pytest.approx((75.0, 0.0))
    assert s.uptime_s == pytest.approx(12345.67)
    assert (s.ram_total_mib, s.ram_used_mib) == (1000, 500)
    assert s.cpu_temp_c == pytest.approx(48.312)
    empty = read_system(tmp_path / "nothing", tmp_path / "nothing")
    assert math.isnan(empty.uptime_s) and empty.ram_total_mib is None and empty.cpu_temp_c is None


@lockstep
async def test_tcpin_server_transport_takes_the_newest_client():
    link = await MavLink.connect("tcpin://127.0.0.1:0")
    port = link.local_address[1]
    peer = Peer(f"tcp:127.0.0.1:{port}")
    peer.start_heartbeats()
    await link.wait_connected(2.0)
    hb = await peer.wait("HEARTBEAT", 2.0, cond=lambda m: m.get_srcComponent() == 191)
    assert hb.autopilot == mavlink2.MAV_AUTOPILOT_INVALID
    peer.auto_ack[mavlink2.MAV_CMD_NAV_LAND] = 0
    assert (await link.command_long(mavlink2.MAV_CMD_NAV_LAND)).result == 0
    peer.close()
    peer2 = Peer(f"tcp:127.0.0.1:{port}")
    peer2.auto_ack[mavlink2.MAV_CMD_NAV_LAND] = 0
    peer2.start_heartbeats()
    await asyncio.sleep(1.5)
    assert (await link.command_long(mavlink2.MAV_CMD_NAV_LAND)).attempts == 1
    peer2.close()
    await link.close()


@lockstep
async def test_same_command_concurrently_is_serialised_different_ones_are_not():
    loop = asyncio.get_running_loop()
    link, peer = await connected_pair(command_timeout_s=0.5, command_retries=0)
    a = loop.create_task(link.command_long(mavlink2.MAV_CMD_NAV_LAND))
    b = loop.create_task(link.command_long(mavlink2.MAV_CMD_NAV_LAND))
    c = loop.create_task(link.command_long(mavlink2.MAV_CMD_COMPONENT_ARM_DISARM, [1]))
    await asyncio.sleep(0.01)
    sent = [m.command for m in peer.of_type("COMMAND_LONG")]
    # one LAND in flight (its ACK could not be told from the other's), ARM alongside it
    assert sorted(sent) == sorted([mavlink2.MAV_CMD_NAV_LAND,
                                   mavlink2.MAV_CMD_COMPONENT_ARM_DISARM])
    for m in peer.of_type("COMMAND_LONG"):
        peer.ack(m, 0)
    assert (await a).result == 0 and (await c).result == 0
    await asyncio.sleep(0.01)
    assert [m.command for m in peer.of_type("COMMAND_LONG")].count(mavlink2.MAV_CMD_NAV_LAND) == 2
    peer.ack(peer.of_type("COMMAND_LONG")[-1], 0)
    assert (await b).result == 0
    peer.close()
    await link.close()
