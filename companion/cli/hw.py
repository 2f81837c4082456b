"""``panelsweep hw check``: a guided self-test of the machine's devices.

Each servo to the safe configuration of section VI (servo 105°, 115° = link 75°, 65°) and back
through a 10° excursion; the slider homed to its start switch and moved a short way with the
encoder checked against the direction and distance; the limit switches read; the IMU read with its
calibration status; a brush pulse. One PASS/FAIL/SKIP row per check in a table; exit code 0 if all
passed, 1 if any failed, 2 if the machine has no such hardware (or a config is wrong).

``--hardware sim`` runs the same self-test against the standalone simulated machine
(``sim_bridge.sim_hw``) on the lockstep clock, so the self-test itself runs in CI.

``panelsweep hw pins [--config FILE]`` validates a hardware config and prints its pin map.
"""

from __future__ import annotations

import argparse
import sys
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

if TYPE_CHECKING:  # annotations only: --help stays fast
    from rich.console import Console

    from hardware.interfaces import HardwareSet
    from mission.airframe import Airframe

__all__ = ["SAFE_LINK_DEG", "CheckResult", "register", "run_self_test"]

#: Link angles (deg) of the safe test pose: section VI's start, servo (105°, 115°).
SAFE_LINK_DEG = (75.0, 65.0)
EXCURSION_DEG = 10.0
SERVO_TEST_SPEED_DEG_S = 30.0
SLIDER_TEST_MOVE_M = 0.020
SLIDER_TEST_DUTY = 0.5
BRUSH_TEST_DUTY = 0.3


@dataclass
class CheckResult:
    """One row of the self-test table."""

    device: str
    check: str
    status: str  # "PASS" | "FAIL" | "SKIP"
    detail: str = ""


@dataclass
class _Trace:
    t: list[float] = field(default_factory=list)
    pos: list[float] = field(default_factory=list)
    duty: list[float] = field(default_factory=list)


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add ``hw check`` and ``hw pins`` to the panelsweep parser."""
    p = subparsers.add_parser("hw", help="hardware drivers: self-test of servos, slider, IMU, "
                                         "brush")
    sub = p.add_subparsers(dest="hw_command", metavar="SUBCOMMAND", parser_class=type(p))
    sub.required = True
    c = sub.add_parser("check", help="guided self-test, PASS/FAIL per device")
    c.add_argument("--hardware", choices=("pi", "sim"), default="pi",
                   help="pi: the drivers on this Raspberry Pi; sim: the simulated machine")
    c.add_argument("--config", default=None,
                   help="hardware config TOML (pins, buses, addresses); default pi-default")
    c.add_argument("--airframe", default=None, help="airframe preset name or TOML file")
    c.add_argument("--yes", action="store_true", help="do not ask before moving the arm")
    c.add_argument("--plot", default=None, help="write a PNG of the slider and servo traces")
    c.set_defaults(func=_cmd_check)
    pins = sub.add_parser("pins", help="validate a hardware config and print its pin map")
    pins.add_argument("--config", default=None, help="hardware config TOML; default pi-default")
    pins.set_defaults(func=_cmd_pins)


def _cmd_pins(args: argparse.Namespace) -> int:
    from rich.console import Console
    from rich.table import Table

    from hardware.config import BCM_TO_HEADER, load_hardware_config

    cfg = load_hardware_config(args.config)  # every problem, with file/field/value/reason
    table = Table(title=f"pin map {cfg.name} ({cfg.source})")
    for col in ("config key", "BCM", "header pin"):
        table.add_column(col)
    rows = sorted(cfg.gpio_pins().items(), key=lambda kv: BCM_TO_HEADER[kv[1]])
    for key, pin in rows:
        table.add_row(key, f"GPIO {pin}", str(BCM_TO_HEADER[pin]))
    if cfg.uses_i2c():
        table.add_row(f"i2c.bus {cfg.i2c.bus}", "GPIO 2/3" if cfg.i2c.bus == 1 else "-",
                      "3/5" if cfg.i2c.bus == 1 else "-")
    if cfg.servos.backend == "pca9685":
        table.add_row("servos.pca9685_address", f"{cfg.servos.pca9685_address:#04x}",
                      f"channels {cfg.servos.q1.channel}, {cfg.servos.q2.channel}")
    if cfg.imu.source == "bno055":
        table.add_row("imu.address", f"{cfg.imu.address:#04x}", "BNO055")
    if cfg.telem2_uart:
        table.add_row("telem2_uart", "GPIO 14/15", "8/10")
    Console().print(table)
    return 0


def _cmd_check(args: argparse.Namespace) -> int:
    from rich.console import Console

    from companion.cli._args import check_output
    from hardware.config import load_hardware_config
    from mission.airframe import load_airframe

    check_output("--plot", args.plot, ".png")

    console = Console()
    af = load_airframe(args.airframe)
    if args.hardware == "pi":
        cfg = load_hardware_config(args.config)  # a bad map is refused before anything opens
        from hardware.pi import pi_hardware_problems

        problems = pi_hardware_problems(cfg.i2c.bus if cfg.uses_i2c() else None)
        if problems:
            sys.stderr.write("panelsweep: hw check: no Raspberry Pi hardware on this machine: "
                             + "; ".join(problems) + " (use --hardware sim to check the "
                             "self-test against the simulated machine)\n")
            return 2
        if not args.yes and sys.stdin.isatty():
            console.print("[bold]The arm, the slider and the brush will move.[/] Keep clear, "
                          "propellers off.")
            if input("Continue? [y/N] ").strip().lower() not in ("y", "yes"):
                return 1
        import asyncio

        async def main() -> list[CheckResult]:
            from hardware.factory import open_hardware

            hw = open_hardware(cfg, af, "pi", clock=asyncio.get_running_loop().time)
            return await run_self_test(hw, af, console=console, plot=args.plot)

        results = asyncio.run(main())
    else:
        from hardware.interfaces import HardwareError

        try:
            from sim_bridge.sim_hw import standalone_sim_hardware
        except ImportError as exc:
            raise HardwareError(f"the sim hardware backend is not available: {exc}") from None
        from sim_bridge.clock import run_lockstep

        async def main_sim() -> list[CheckResult]:
            hw = standalone_sim_hardware(af)
            return await run_self_test(hw, af, console=console, plot=args.plot)

        results = run_lockstep(main_sim())
    _print_table(console, results, args.hardware)
    return 1 if any(r.status == "FAIL" for r in results) else 0


async def run_self_test(hw: HardwareSet, af: Airframe, *, console: Console | None = None,
                        plot: str | None = None) -> list[CheckResult]:
    """Run every check on ``hw`` (a :class:`hardware.interfaces.HardwareSet`) and close it.

    Each check is isolated: an exception fails that row, the others still run. The hardware is
    closed at the end whatever happens (cancellation included): brush off, motor off, servos
    holding.
    """
    from rich.progress import Progress

    from hardware.interfaces import closing_all

    results: list[CheckResult] = []
    trace = _Trace()
    servo_trace: dict[str, tuple[list[float], list[float]]] = {}
    # factories, not coroutines: a cancelled run must not leave never-awaited coroutines
    steps = [(s.name, "safe angle and back",
              lambda s=s, i=i: _servo_check(s, i, servo_trace))
             for i, s in enumerate(hw.servos)]
    steps += [(hw.slider.name, "homing", lambda: _homing_check(hw.slider, af)),
              (hw.slider.name, "short move, encoder", lambda: _move_check(hw.slider, trace)),
              (hw.slider.name, "limit switches", lambda: _switch_check(hw.slider)),
              (getattr(hw.imu, "name", "imu"), "reading, calibration",
               lambda: _imu_check(hw.imu)),
              (hw.brush.name, "pulse", lambda: _brush_check(hw.brush))]
    with closing_all(hw), Progress(console=console, transient=True) as progress:
        task = progress.add_task("self-test", total=len(steps))
        for device, check, make in steps:
            progress.update(task, description=f"{device}: {check}")
            try:
                status, detail = await make()
            except Exception as exc:  # one device failing must not stop the others
                status, detail = "FAIL", f"{type(exc).__name__}: {exc}"
            results.append(CheckResult(device, check, status, detail))
            progress.advance(task)
    if plot:
        _plot(plot, trace, servo_trace)
    return results


async def _stream(servo, q: float, speed: float, timeout_s: float, log) -> bool:
    """Stream set-points at 50 Hz until the commanded angle reaches q (rad)."""
    import asyncio

    loop = asyncio.get_running_loop()
    deadline = loop.time() + timeout_s
    while loop.time() < deadline:
        got = servo.set_angle(q)
        log[0].append(loop.time())
        log[1].append(got)
        if abs(got - q) < 1e-9:
            return True
        await asyncio.sleep(0.02)
    return False


async def _servo_check(servo, index: int, traces) -> tuple[str, str]:
    import math

    safe = math.radians(SAFE_LINK_DEG[index])
    out = safe + math.radians(EXCURSION_DEG)  # towards mid-range (90°) for both joints
    speed = math.radians(SERVO_TEST_SPEED_DEG_S)
    servo.set_speed_limit(speed)
    log: tuple[list[float], list[float]] = ([], [])
    traces[servo.name] = log
    budget = 2 * math.pi / speed + 1.0
    for target in (safe, out, safe):
        if not await _stream(servo, target, speed, budget, log):
            return "FAIL", (f"commanded {math.degrees(servo.commanded_angle()):.1f}° did not "
                            f"reach {math.degrees(target):.1f}°")
    if abs(servo.commanded_angle() - safe) > 1e-9:
        return "FAIL", "did not return to the safe angle"
    return "PASS", (f"link {SAFE_LINK_DEG[index]:.0f}° → {math.degrees(out):.0f}° → "
                    f"{SAFE_LINK_DEG[index]:.0f}° (servo {180 - SAFE_LINK_DEG[index]:.0f}°)")


async def _homing_check(slider, af) -> tuple[str, str]:
    timeout = 1.5 * af.slider.L_s_m / af.slider.max_speed_m_s + 5.0
    await slider.home(timeout_s=timeout)
    st = slider.status()
    if not st.homed:
        return "FAIL", "home() returned but the slider does not report homed"
    lo = af.slider.d_c_min_m
    if not lo <= st.position_m <= lo + 0.05:
        return "FAIL", f"d_c = {st.position_m * 1000:.1f} mm after homing (expected just above " \
                       f"{lo * 1000:.2f} mm)"
    return "PASS", f"start switch found, d_c = {st.position_m * 1000:.1f} mm after back-off"


async def _drive_until(slider, duty: float, done, timeout_s: float, trace: _Trace) -> bool:
    import asyncio

    loop = asyncio.get_running_loop()
    deadline = loop.time() + timeout_s
    blocked_since = None
    try:
        while loop.time() < deadline:
            st = slider.status()
            trace.t.append(st.t)
            trace.pos.append(st.position_m)
            trace.duty.append(st.duty)
            if done(st):
                return True
            slider.drive(duty)
            if slider.status().duty == 0.0:  # a limit switch refuses the motion
                blocked_since = loop.time() if blocked_since is None else blocked_since
                if loop.time() - blocked_since > 0.3:
                    return False
            else:
                blocked_since = None
            await asyncio.sleep(0.01)
        return False
    finally:
        slider.drive(0.0)


async def _move_check(slider, trace: _Trace) -> tuple[str, str]:
    st0 = slider.status()
    if not st0.homed:
        return "SKIP", "not homed"
    target = st0.position_m + SLIDER_TEST_MOVE_M
    # the no-load speed is ~13 mm/s (section II-F): 20 mm at half duty takes ~3 s
    ok = await _drive_until(slider, SLIDER_TEST_DUTY, lambda s: s.position_m >= target, 10.0,
                            trace)
    st1 = slider.status()
    moved = st1.position_m - st0.position_m
    dcounts = st1.counts - st0.counts
    back = await _drive_until(slider, -SLIDER_TEST_DUTY,
                              lambda s: s.position_m <= st0.position_m, 10.0, trace)
    if not ok:
        return "FAIL", f"moved {moved * 1000:+.1f} mm ({dcounts:+d} counts) for +20 mm asked"
    if dcounts <= 0:
        return "FAIL", f"encoder counted {dcounts:+d} while d_c grew: invert_encoder?"
    if not back:
        return "FAIL", "did not come back to the start of the move"
    return "PASS", f"+{moved * 1000:.1f} mm = {dcounts:+d} counts, and back"


async def _switch_check(slider) -> tuple[str, str]:
    st = slider.status()
    if not st.homed:
        return "SKIP", "not homed (the start switch is checked by homing)"
    if st.at_end:
        return "FAIL", (f"end switch reads pressed at d_c = {st.position_m * 1000:.0f} mm: stuck,"
                        " or wired normally-closed (switch_active_low)")
    if st.at_start:
        return "FAIL", "start switch still pressed after the back-off"
    return "PASS", "start: pressed at homing, released after; end: released"


async def _imu_check(imu) -> tuple[str, str]:
    import asyncio
    import math

    if imu is None:
        return "SKIP", "no IMU configured"
    if type(imu).__name__ == "AutopilotAttitudeImu":
        return "SKIP", "attitude comes from the autopilot's ATTITUDE (checked by the link)"
    loop = asyncio.get_running_loop()
    deadline = loop.time() + 2.0
    s = imu.read()
    while s is None and loop.time() < deadline:
        await asyncio.sleep(0.05)
        s = imu.read()
    if s is None:
        return "FAIL", "no attitude within 2 s"
    vals = (s.roll, s.pitch, s.yaw, s.roll_rate, s.pitch_rate, s.yaw_rate)
    if not all(math.isfinite(v) for v in vals):
        return "FAIL", f"non-finite sample {vals}"
    cal = ""
    if hasattr(imu, "calibration_status"):
        sysc, g, a, m = imu.calibration_status()
        cal = f", calibration sys {sysc} gyro {g} accel {a} mag {m}"
    text = (f"roll {math.degrees(s.roll):+.1f}° pitch {math.degrees(s.pitch):+.1f}° "
            f"yaw {math.degrees(s.yaw):.0f}°{cal}")
    if max(abs(s.roll), abs(s.pitch)) > math.radians(45):
        return "FAIL", text + " (level the machine, or check imu.mounting)"
    if not s.calibrated:
        return "FAIL", text + " (not calibrated: move it in a figure eight)"
    return "PASS", text


async def _brush_check(brush) -> tuple[str, str]:
    import asyncio

    try:
        brush.set_duty(BRUSH_TEST_DUTY)
        on = brush.duty()
        await asyncio.sleep(0.5)
    finally:
        brush.set_duty(0.0)
    off = brush.duty()
    if on <= 0 or off != 0.0:
        return "FAIL", f"duty read back {on:.2f} on, {off:.2f} off"
    return "PASS", f"0.5 s at duty {on:.2f}, then off"


def _print_table(console, results: list[CheckResult], backend: str) -> None:
    from rich.table import Table

    table = Table(title=f"panelsweep hw check ({backend})")
    for col in ("device", "check", "result", "detail"):
        table.add_column(col)
    style = {"PASS": "green", "FAIL": "bold red", "SKIP": "yellow"}
    for r in results:
        table.add_row(r.device, r.check, f"[{style[r.status]}]{r.status}[/]", r.detail)
    console.print(table)
    n_fail = sum(r.status == "FAIL" for r in results)
    console.print(f"{len(results) - n_fail} of {len(results)} checks without failure")


def _plot(path: str, trace: _Trace, servos) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    fig, (a1, a2) = plt.subplots(2, 1, figsize=(7, 6))
    for name, (t, q) in servos.items():
        a1.plot(t, np.degrees(q), label=name)
    a1.set_ylabel("commanded link angle (deg)")
    a1.legend()
    a2.plot(trace.t, np.asarray(trace.pos) * 1000, label="d_c (mm)")
    a2b = a2.twinx()
    a2b.step(trace.t, trace.duty, color="tab:red", where="post", label="duty")
    a2.set_xlabel("t (s)")
    a2.set_ylabel("d_c (mm)")
    a2b.set_ylabel("duty")
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
