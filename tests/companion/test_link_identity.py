"""Who may talk to the companion's link (issue 13), each attack with real sockets.

- udpout took datagrams from anyone: 32 unsigned HEARTBEATs claiming to be the autopilot in
  LOITER from another port were the autopilot's mode; now they are dropped and counted;
- udpin replied to whoever sent the last valid frame: one PING from a second sender took all
  outgoing traffic; now the reply address is the autopilot's, locked on its first heartbeat;
- udpin without a host listened on every interface; now on the loopback;
- the simulator kept a channel per UDP sender forever; now idle senders expire.
"""

from __future__ import annotations

import asyncio
import socket

from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from companion.link import MavLink, parse_url

GUIDED, LOITER = 4, 5


class _Peer:
    """A UDP socket that speaks MAVLink as system ``sysid``/``compid``."""

    def __init__(self, sysid: int = 1, compid: int = 1, port: int = 0):
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", port))
        self.sock.setblocking(False)
        self.mav = mavlink2.MAVLink(None, srcSystem=sysid, srcComponent=compid)

    @property
    def address(self) -> tuple[str, int]:
        return self.sock.getsockname()

    def heartbeat(self, mode: int) -> bytes:
        return self.mav.heartbeat_encode(
            mavlink2.MAV_TYPE_HEXAROTOR, mavlink2.MAV_AUTOPILOT_ARDUPILOTMEGA,
            mavlink2.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, mode, mavlink2.MAV_STATE_ACTIVE
        ).pack(self.mav)

    def ping(self) -> bytes:
        return self.mav.ping_encode(0, 0, 0, 0).pack(self.mav)

    def send(self, data: bytes, to: tuple[str, int]) -> None:
        self.sock.sendto(data, to)

    def received(self) -> list[tuple[bytes, tuple[str, int]]]:
        out = []
        while True:
            try:
                out.append(self.sock.recvfrom(65535))
            except BlockingIOError:
                return out

    def close(self) -> None:
        self.sock.close()


def test_udpout_drops_a_spoofed_autopilot_from_another_port():
    async def run() -> tuple[int, int, tuple[str, int]]:
        autopilot, attacker = _Peer(), _Peer()
        link = MavLink(f"udpout://127.0.0.1:{autopilot.address[1]}")
        await link.start()
        try:
            local = link.local_address
            autopilot.send(autopilot.heartbeat(GUIDED), ("127.0.0.1", local[1]))
            await link.wait_connected(2.0)
            for _ in range(32):
                attacker.send(attacker.heartbeat(LOITER), ("127.0.0.1", local[1]))
                await asyncio.sleep(0.005)
            await asyncio.sleep(0.2)
            return link.autopilot.last_heartbeat.custom_mode, link.stats.foreign_datagrams, local
        finally:
            await link.close()
            autopilot.close()
            attacker.close()

    mode, foreign, local = asyncio.run(run())
    assert mode == GUIDED                  # the spoofed LOITER never became the autopilot's mode
    assert foreign == 32
    assert local[0] == "127.0.0.1"         # a loopback peer: the socket is not on the network


def test_udpin_reply_address_does_not_follow_another_sender():
    async def run() -> tuple[int, int, int]:
        autopilot, attacker = _Peer(), _Peer(sysid=200, compid=190)
        link = MavLink("udpin://127.0.0.1:0", heartbeat_rate_hz=20.0)
        await link.start()
        try:
            port = link.local_address[1]
            autopilot.send(autopilot.heartbeat(GUIDED), ("127.0.0.1", port))
            await link.wait_connected(2.0)
            attacker.send(attacker.ping(), ("127.0.0.1", port))
            attacker.send(attacker.heartbeat(LOITER), ("127.0.0.1", port))
            await asyncio.sleep(0.1)
            autopilot.received()
            attacker.received()
            await asyncio.sleep(0.5)               # ~10 of our heartbeats
            return (len(autopilot.received()), len(attacker.received()),
                    link.stats.foreign_datagrams)
        finally:
            await link.close()
            autopilot.close()
            attacker.close()

    to_autopilot, to_attacker, foreign = asyncio.run(run())
    assert to_autopilot >= 5 and to_attacker == 0
    assert foreign == 2


def test_udpin_before_the_autopilot_a_second_sender_does_not_take_the_traffic():
    async def run() -> tuple[int, int, int, int]:
        first, second = _Peer(sysid=255, compid=190), _Peer(sysid=200, compid=190)
        autopilot = _Peer()
        link = MavLink("udpin://127.0.0.1:0", heartbeat_rate_hz=20.0)
        await link.start()
        try:
            port = link.local_address[1]
            first.send(first.ping(), ("127.0.0.1", port))
            await asyncio.sleep(0.05)
            second.send(second.ping(), ("127.0.0.1", port))
            await asyncio.sleep(0.4)
            got = len(first.received()), len(second.received())
            autopilot.send(autopilot.heartbeat(GUIDED), ("127.0.0.1", port))
            await link.wait_connected(2.0)
            await asyncio.sleep(0.05)
            first.received()
            await asyncio.sleep(0.4)
            return (*got, len(first.received()), len(autopilot.received()))
        finally:
            await link.close()
            for p in (first, second, autopilot):
                p.close()

    first_before, second_before, first_after, autopilot_after = asyncio.run(run())
    assert first_before >= 3 and second_before == 0
    assert first_after == 0 and autopilot_after >= 3   # the autopilot's heartbeat locks it


def test_udpin_listens_on_the_loopback_unless_told_otherwise():
    assert parse_url("udpin://:14550").host == "127.0.0.1"
    assert parse_url("udp::14550").host == "127.0.0.1"
    assert parse_url("udpin://0.0.0.0:14550").host == "0.0.0.0"


def test_sim_forgets_idle_udp_senders(monkeypatch):
    import sim_bridge.server as server

    monkeypatch.setattr(server, "UDP_IDLE_S", 2.0)

    async def run() -> tuple[int, int, int]:
        async with server.start_sim("arducopter", endpoints=["udpin:127.0.0.1:0"]) as sim:
            port = sim.endpoints[0].address[1]
            base = len(sim.autopilot.channels)
            senders = [_Peer(sysid=200, compid=190) for _ in range(200)]
            for s in senders:
                s.send(s.heartbeat(0), ("127.0.0.1", port))
            during = 0
            for _ in range(150):        # until every datagram is read (a loaded machine)
                await asyncio.sleep(0.01)
                during = max(during, len(sim.autopilot.channels))
                if sim.autopilot.stats.packets >= len(senders):
                    break
            for s in senders:
                s.close()
            await asyncio.sleep(5.5)
            return base, during, len(sim.autopilot.channels)

    base, during, after = asyncio.run(run())
    assert during - base == server.MAX_UDP_PEERS     # bounded even during the flood
    assert after == base                              # and forgotten once idle
