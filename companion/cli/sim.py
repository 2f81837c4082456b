"""``panelsweep sim``: run the simulated vehicle (plant + autopilot) on its own, so that
QGroundControl, MAVProxy, MAVSDK or a pymavlink script can connect to it and fly it."""

from __future__ import annotations

import argparse

__all__ = ["register"]

_DEFAULT_LISTEN = ("udpout:127.0.0.1:14550", "tcpin:127.0.0.1:5760")


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add ``sim`` to the panelsweep parser."""
    from companion.cli._args import add_airframe_path_flag, add_signing_key_option

    p = subparsers.add_parser(
        "sim", help="run the simulated autopilot and vehicle for MAVLink clients",
        description="Run the simulated hexacopter with an ArduCopter-like (or PX4-like) "
                    "autopilot behind MAVLink 2 endpoints. Default endpoints: "
                    f"{' and '.join(_DEFAULT_LISTEN)} (QGroundControl and MAVProxy listen on "
                    "UDP 14550; TCP 5760 as SITL). Nothing but HEARTBEAT is streamed until a "
                    "client asks (SET_MESSAGE_INTERVAL / REQUEST_DATA_STREAM), as on a real "
                    "ArduCopter companion port.")
    p.add_argument("--flavor", choices=("arducopter", "px4"), default="arducopter",
                   help="autopilot to emulate (default arducopter)")
    p.add_argument("--listen", action="append", metavar="URL", default=None,
                   help="endpoint, repeatable: udpout:HOST:PORT (send to a listening client), "
                        "udpin:HOST:PORT or udp:HOST:PORT (bind; clients send first), "
                        "tcpin:HOST:PORT or tcp:HOST:PORT (TCP server)")
    p.add_argument("--speedup", type=float, default=1.0, metavar="N",
                   help="simulated seconds per wall second (default 1: real time)")
    p.add_argument("--world", metavar="MISSION.yaml", default=None,
                   help="mission file: its origin, airframe and panels make the world")
    p.add_argument("--airframe", metavar="NAME|TOML", default=None,
                   help="airframe preset or file when no --world is given (default preset)")
    p.add_argument("--duration", type=float, default=None, metavar="S",
                   help="stop after S simulated seconds (default: run until Ctrl-C)")
    p.add_argument("--param", action="append", default=[], metavar="NAME=VALUE",
                   help="autopilot parameter override, repeatable (e.g. FS_GCS_ENABLE=1)")
    p.add_argument("--sysid", type=int, default=1, help="MAVLink system id (default 1)")
    p.add_argument("--physics-for-ardupilot", metavar="[HOST][:PORT]", nargs="?",
                   const="127.0.0.1:9002", default=None,
                   help="serve only the plant (vehicle, arm, slider, brush contact, wind) as "
                        "ArduPilot SITL's JSON physics backend on UDP HOST:PORT (default "
                        "127.0.0.1:9002; SITL: --model JSON --home as printed); ArduPilot flies "
                        "it with its own EKF and controllers and serves MAVLink itself. The arm "
                        "holds its initial pose: to drive it, let the companion host the physics "
                        "(panelsweep fly --hardware sim --physics-for-ardupilot)")
    add_airframe_path_flag(p)
    add_signing_key_option(p, "MAVLink 2 signing: 32-byte key file (raw or 64 hex digits, "
                              "mode 0600); every link signs and refuses unsigned input but "
                              "RADIO_STATUS/RADIO, as ArduPilot with a key set")
    p.set_defaults(func=_run)


def _parse_params(items: list[str]) -> dict[str, float]:
    from mission.errors import PanelsweepError

    out: dict[str, float] = {}
    for item in items:
        name, sep, value = item.partition("=")
        try:
            if not sep or not name:
                raise ValueError("expected NAME=VALUE")
            out[name.strip().upper()] = float(value)
        except ValueError as exc:
            raise PanelsweepError(f"--param {item!r}: {exc}") from None
    return out


def _run(args: argparse.Namespace) -> int:
    import math

    from mission.errors import PanelsweepError

    if not (math.isfinite(args.speedup) and args.speedup > 0):
        raise PanelsweepError(f"--speedup = {args.speedup!r}: must be a number > 0")
    if args.duration is not None and not (math.isfinite(args.duration) and args.duration > 0):
        raise PanelsweepError(f"--duration = {args.duration!r}: must be a number of seconds > 0")
    if not 1 <= args.sysid <= 255:
        raise PanelsweepError(f"--sysid = {args.sysid}: must be 1..255")
    if args.physics_for_ardupilot is not None:
        return _run_physics(args)
    listen = list(args.listen) if args.listen else list(_DEFAULT_LISTEN)
    from sim_bridge.server import parse_endpoint

    for url in listen:
        try:
            parse_endpoint(url)
        except ValueError as exc:
            raise PanelsweepError(f"--listen: {exc}") from None
    params = _parse_params(args.param)
    args.signing_key_bytes = None
    if args.signing_key is not None:
        from companion.link import load_private_signing_key

        args.signing_key_bytes = load_private_signing_key(args.signing_key)
    mission = None
    if args.world is not None:
        from mission.loader import load_mission

        # MissionError -> one line per problem, exit 2
        mission = load_mission(args.world, allow_airframe_path=args.allow_airframe_path)

    from sim_bridge.clock import run_realtime

    return run_realtime(_serve(args, listen, params, mission), speedup=args.speedup)


async def _serve(args: argparse.Namespace, listen: list[str], params: dict[str, float],
                 mission: object) -> int:
    import asyncio
    import contextlib
    import signal

    from rich.console import Console
    from rich.live import Live
    from rich.table import Table

    from mission.errors import PanelsweepError
    from sim_bridge.server import start_sim

    console = Console(stderr=True)
    loop = asyncio.get_running_loop()
    try:
        cm = start_sim(args.flavor, listen, mission=mission, airframe=args.airframe,
                       params=params, sysid=args.sysid, signing_key=args.signing_key_bytes)
        sim = await cm.__aenter__()
    except ValueError as exc:   # unknown parameter names
        raise PanelsweepError(f"--param: {exc}") from None
    except OSError as exc:      # port in use, address not available
        raise PanelsweepError(f"--listen {' '.join(listen)}: cannot open: {exc}") from None
    try:
        for ep in sim.endpoints:
            console.print(f"[bold]{ep.kind}[/bold] {ep.url} -> {ep.address[0]}:{ep.address[1]}")
        console.print(f"{args.flavor} sysid {args.sysid}, speedup {args.speedup:g}"
                      + (f", {args.duration:g} s" if args.duration else ", Ctrl-C to stop"))

        def status() -> Table:
            ap = sim.autopilot
            st = ap.world.vehicle.state
            t = Table(show_header=True, header_style="bold", box=None)
            for col in ("sim t (s)", "mode", "armed", "alt (m)", "pos N/E (m)", "battery (V)",
                        "links", "rx", "bad"):
                t.add_column(col)
            home = ap.home_ned
            alt = -(float(st.pos_ned[2]) - (float(home[2]) if home is not None else 0.0))
            s = ap.stats
            t.add_row(f"{ap.time_boot_s:8.1f}", ap.mode, "yes" if ap.armed else "no",
                      f"{alt:6.2f}", f"{st.pos_ned[0]:.2f},{st.pos_ned[1]:.2f}",
                      f"{st.battery_v:5.2f}", str(len(ap.channels)), str(s.packets),
                      str(s.malformed + s.truncated + s.unknown))
            return t

        t_end = None if args.duration is None else loop.time() + args.duration
        # Ctrl-C or SIGTERM (a supervisor, a test harness): stop cleanly, sockets closed and
        # the link counters printed, exit 0
        stop = asyncio.Event()
        for sig in (signal.SIGINT, signal.SIGTERM):
            with contextlib.suppress(NotImplementedError, RuntimeError, ValueError):
                loop.add_signal_handler(sig, stop.set)
        with Live(status(), console=console, refresh_per_second=4, transient=False) as live:
            while not stop.is_set() and (t_end is None or loop.time() < t_end):
                with contextlib.suppress(TimeoutError):
                    await asyncio.wait_for(stop.wait(), min(0.5 * args.speedup, 1.0))
                live.update(status())
    finally:
        await cm.__aexit__(None, None, None)
    s = sim.stats
    console.print()
    console.print(f"done: {s.packets} messages in, {s.malformed} malformed, {s.truncated} "
                  f"truncated, {s.unknown} unknown, {s.not_for_us} for other systems")
    return 0


def _run_physics(args: argparse.Namespace) -> int:
    """``--physics-for-ardupilot``: the plant as SITL's JSON backend, until Ctrl-C/SIGTERM or
    ``--duration`` wall seconds (SITL sets the pace: lockstep on its servo frames)."""
    import asyncio

    from mission.errors import PanelsweepError
    from sim_bridge.ardupilot_json import parse_address

    given = [name for name, v in (("--listen", args.listen), ("--param", args.param),
                                  ("--flavor", args.flavor != "arducopter" or None),
                                  ("--speedup", args.speedup != 1.0 or None)) if v]
    if given:
        raise PanelsweepError(f"--physics-for-ardupilot: {', '.join(given)} do not apply (SITL "
                              "serves MAVLink, holds the parameters and sets the pace: give "
                              "them to SITL)")
    try:
        host, port = parse_address(args.physics_for_ardupilot)
    except ValueError as exc:
        raise PanelsweepError(f"--physics-for-ardupilot = {exc}") from None
    mission = None
    if args.world is not None:
        from mission.loader import load_mission

        mission = load_mission(args.world, allow_airframe_path=args.allow_airframe_path)
    return asyncio.run(_serve_physics(args, host, port, mission))


async def _serve_physics(args: argparse.Namespace, host: str, port: int, mission: object) -> int:
    import asyncio
    import contextlib
    import signal

    from rich.console import Console

    from mission.airframe import load_airframe
    from mission.errors import PanelsweepError
    from sim_bridge.ardupilot_json import (
        SITL_RATE_HZ,
        ArduPilotJsonPhysics,
        serve_json_physics,
        sitl_home,
    )
    from sim_bridge.world import World

    console = Console(stderr=True)
    if mission is not None:
        world = World.from_mission(mission, physics_hz=SITL_RATE_HZ)
    else:
        world = World(load_airframe(args.airframe), physics_hz=SITL_RATE_HZ)
    physics = ArduPilotJsonPhysics(world)
    try:
        transport, proto = await serve_json_physics(physics, host, port)
    except OSError as exc:
        raise PanelsweepError(f"--physics-for-ardupilot {host}:{port}: cannot open: {exc}"
                              ) from None
    loop = asyncio.get_running_loop()
    stop = asyncio.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        with contextlib.suppress(NotImplementedError, RuntimeError, ValueError):
            loop.add_signal_handler(sig, stop.set)
    console.print(f"JSON physics for ArduPilot SITL on udp {host}:{port}; start SITL with "
                  f"--model JSON --home {sitl_home(world)} (hexa-X: FRAME_CLASS 2, FRAME_TYPE 1)")
    max_alt = 0.0
    try:
        t_end = None if args.duration is None else loop.time() + args.duration
        while not stop.is_set() and (t_end is None or loop.time() < t_end):
            with contextlib.suppress(TimeoutError):
                await asyncio.wait_for(stop.wait(), 1.0)
            max_alt = max(max_alt, -float(world.vehicle.body_position[2]))
    finally:
        transport.close()
    console.print(f"done: {physics.frames} frames ({world.t:.1f} s simulated), "
                  f"{physics.repeats} repeated, {physics.restarts} SITL restarts, "
                  f"{physics.bad_packets} bad packets, max altitude {max_alt:.2f} m, "
                  f"SITL at {proto.peer[0]}:{proto.peer[1]}" if proto.peer else
                  f"done: no servo packet from SITL reached udp {host}:{port}")
    return 0
