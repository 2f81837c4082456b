"""The virtual-time loops of sim_bridge.clock: jumps, ordering, loopback sockets, executors."""

from __future__ import annotations

import asyncio
import itertools
import socket
import time

import pytest

from sim_bridge.clock import RealtimeLoop, VirtualTimeLoop, run_lockstep, run_realtime


def test_hour_long_sleep_takes_no_wall_time() -> None:
    async def main() -> tuple[float, float]:
        loop = asyncio.get_running_loop()
        t0 = loop.time()
        await asyncio.sleep(3600)
        return t0, loop.time()

    w0 = time.perf_counter()
    t0, t1 = run_lockstep(main())
    wall = time.perf_counter() - w0
    assert t0 == 0.0
    assert t1 == pytest.approx(3600.0, abs=1e-9)
    assert wall < 0.5


def test_timers_fire_in_order_at_their_virtual_times() -> None:
    async def main() -> list[tuple[str, float]]:
        loop = asyncio.get_running_loop()
        fired: list[tuple[str, float]] = []

        async def at(name: str, delay: float) -> None:
            await asyncio.sleep(delay)
            fired.append((name, loop.time()))

        loop.call_later(2.5, lambda: fired.append(("cb", loop.time())))
        await asyncio.gather(at("c", 3.0), at("a", 0.001), at("b", 1.0), at("d", 100.0))
        return fired

    fired = run_lockstep(main())
    assert [n for n, _ in fired] == ["a", "b", "cb", "c", "d"]
    for (_, t), want in zip(fired, [0.001, 1.0, 2.5, 3.0, 100.0]):
        assert t == pytest.approx(want, abs=1e-9)


def test_periodic_task_sees_exact_steps() -> None:
    async def main() -> list[float]:
        loop = asyncio.get_running_loop()
        ts = []
        for _ in range(1000):
            await asyncio.sleep(0.0025)
            ts.append(loop.time())
        return ts

    ts = run_lockstep(main())
    assert ts[-1] == pytest.approx(2.5, abs=1e-6)
    assert all(b > a for a, b in itertools.pairwise(ts))


def test_udp_echo_over_loopback_under_lockstep() -> None:
    class Echo(asyncio.DatagramProtocol):
        def connection_made(self, transport: asyncio.BaseTransport) -> None:
            self.transport = transport

        def datagram_received(self, data: bytes, addr: tuple[str, int]) -> None:
            self.transport.sendto(data.upper(), addr)  # type: ignore[attr-defined]

    class Client(asyncio.DatagramProtocol):
        def __init__(self) -> None:
            self.q: asyncio.Queue[bytes] = asyncio.Queue()

        def datagram_received(self, data: bytes, addr: tuple[str, int]) -> None:
            self.q.put_nowait(data)

    async def main() -> tuple[list[bytes], float]:
        loop = asyncio.get_running_loop()
        # a background "physics" timer keeps the loop busy with timers, as the world does
        ticker_stop = asyncio.Event()

        async def ticker() -> None:
            while not ticker_stop.is_set():
                await asyncio.sleep(0.001)

        tick = asyncio.create_task(ticker())
        srv, _ = await loop.create_datagram_endpoint(Echo, local_addr=("127.0.0.1", 0))
        port = srv.get_extra_info("sockname")[1]
        cli_t, cli = await loop.create_datagram_endpoint(
            Client, remote_addr=("127.0.0.1", port))
        got = []
        t0 = loop.time()
        for i in range(50):
            cli_t.sendto(f"ping{i}".encode())
            got.append(await asyncio.wait_for(cli.q.get(), timeout=1.0))
        elapsed = loop.time() - t0
        ticker_stop.set()
        await tick
        cli_t.close()
        srv.close()
        return got, elapsed

    got, elapsed = run_lockstep(main())
    assert got == [f"PING{i}".encode() for i in range(50)]
    # replies arrive without the virtual clock having to run ahead to the 1 s timeouts
    assert elapsed < 0.5


def test_tcp_echo_over_loopback_under_lockstep() -> None:
    async def main() -> bytes:
        async def handle(r: asyncio.StreamReader, w: asyncio.StreamWriter) -> None:
            data = await r.readline()
            w.write(data[::-1])
            await w.drain()
            w.close()

        server = await asyncio.start_server(handle, "127.0.0.1", 0)
        port = server.sockets[0].getsockname()[1]
        r, w = await asyncio.wait_for(asyncio.open_connection("127.0.0.1", port), 5)
        w.write(b"hello\n")
        await w.drain()
        data = await asyncio.wait_for(r.read(), 5)
        w.close()
        server.close()
        await server.wait_closed()
        return data

    assert run_lockstep(main()) == b"\nolleh"


def test_executor_work_is_waited_for_not_jumped_over() -> None:
    async def main() -> tuple[int, float]:
        loop = asyncio.get_running_loop()
        t0 = loop.time()
        # a blocking socket read in a thread, answered from the loop after a virtual delay
        a, b = socket.socketpair()

        async def later() -> None:
            await asyncio.sleep(0.05)
            b.send(b"x")

        task = asyncio.create_task(later())
        data = await asyncio.to_thread(a.recv, 1)
        await task
        a.close()
        b.close()
        return len(data), loop.time() - t0

    n, dt = run_lockstep(main())
    assert n == 1
    assert dt >= 0.05


def test_realtime_speedup_scales_the_clock() -> None:
    async def main() -> float:
        loop = asyncio.get_running_loop()
        t0 = loop.time()
        await asyncio.sleep(1.0)
        return loop.time() - t0

    def once() -> tuple[float, float]:
        w0 = time.perf_counter()
        dt = run_realtime(main(), speedup=20.0)
        return dt, time.perf_counter() - w0

    # a sleep never returns early; on a loaded machine it may wake a few wall ms late (x20):
    # up to three runs, the bounds checked on the last (the first within them); a clock that
    # did not scale, or ran early, fails every run
    runs = []
    for _ in range(3):
        runs.append(once())
        if runs[-1][0] < 1.6 and runs[-1][1] < 0.5:
            break
    assert all(dt >= 1.0 and wall >= 0.05 for dt, wall in runs), runs
    dt, wall = runs[-1]
    assert 1.0 <= dt < 1.6, runs
    assert 0.05 <= wall < 0.5, runs


def test_loop_classes_and_bad_speedup() -> None:
    async def which() -> type:
        return type(asyncio.get_running_loop())

    assert run_lockstep(which()) is VirtualTimeLoop
    assert run_realtime(which(), 5.0) is RealtimeLoop
    coro = which()
    with pytest.raises(ValueError, match="speedup"):
        run_realtime(coro, speedup=0)
    coro.close()


def test_quiet_until_sees_the_next_foreign_timer() -> None:
    async def main() -> tuple[float, float, float]:
        loop = asyncio.get_running_loop()
        assert isinstance(loop, VirtualTimeLoop)
        h = loop.call_later(5.0, lambda: None)
        loop.call_later(7.0, lambda: None)
        a = loop.quiet_until()
        h.cancel()
        b = loop.quiet_until()  # the cancelled head is looked past
        loop.call_soon(lambda: None)
        c = loop.quiet_until()  # something ready: nothing may be skipped
        return a, b, c

    a, b, c = run_lockstep(main())
    assert (a, b, c) == (5.0, 7.0, 0.0)
