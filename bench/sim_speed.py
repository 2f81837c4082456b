"""Real-time factor of the lockstep simulation: simulated seconds per wall second for the full
plant (vehicle + controller, arm kinematics from mission.cog/kinematics, slider motor, brush contact
with a panel, sensors) at its physics rate, measured side by side in one run:

1. lockstep: ``World.run()`` on ``sim_bridge.clock.run_lockstep`` with a 50 Hz "companion" task
   driving the simulated hardware (servos swinging, slider P loop, brush on, in contact);
2. the same plant stepped by ``World.advance`` (no event loop), to show the loop's overhead.

Both the wall-clock ratio and the CPU-time ratio are printed: on a machine shared with other work
the wall ratio drops while the CPU ratio does not. Issue 4 requires ≥ 20× real time.

    /work/venv/bin/python bench/sim_speed.py [--seconds 30] [--physics-hz 400]
"""

from __future__ import annotations

import argparse
import asyncio
import math
import time

import numpy as np

from mission.airframe import load_airframe
from sim_bridge.clock import run_lockstep
from sim_bridge.contracts import PositionTarget
from sim_bridge.sim_hw import sim_hardware
from sim_bridge.world import Panel, World

__all__ = ["main"]

REQUIRED = 20.0


def _world(physics_hz: float) -> World:
    w = World(load_airframe("f550"), physics_hz=physics_hz, gps_error_m=0.02,
              turbulence_m_s=0.3, seed=1)
    # on station at 2 m, with a panel 5 mm above the brush so it is in contact
    w.advance(w.sensors.ekf_delay_s)
    w.vehicle.set_armed(True)
    w.vehicle.set_target(PositionTarget(pos_ned=np.array([0.0, 0.0, -2.0])))
    w.advance(6.0)
    b = np.array(w.arm.brush_ned)
    proto = Panel("P", (0.0, 0.0, 0.0), math.pi, math.radians(10), 1.0, 1.2)
    corner = b - proto.surface_point(0.5, 0.3, -0.005)
    w.add_panel(Panel("P", tuple(corner), math.pi, math.radians(10), 1.0, 1.2))
    w.arm.brush_duty = 1.0
    return w


async def _companion(world: World, seconds: float) -> None:
    """50 Hz: swing the arm, hold the slider on a moving set-point, brush on."""
    hw = sim_hardware(world, prehomed=True)
    loop = asyncio.get_running_loop()
    t0 = loop.time()
    q1_0, q2_0 = world.arm.q_a
    for s in hw.servos:
        s.set_speed_limit(1.0)
    hw.brush.set_duty(1.0)
    while loop.time() - t0 < seconds:
        t = loop.time() - t0
        a = math.radians(4.0) * math.sin(2 * math.pi * 0.2 * t)
        hw.servos[0].set_angle(q1_0 + a)
        hw.servos[1].set_angle(q2_0 - a)
        d_set = 0.10 + 0.03 * math.sin(2 * math.pi * 0.05 * t)
        st = hw.slider.status()
        hw.slider.drive(max(-1.0, min(1.0, 40.0 * (d_set - st.position_m))))
        await asyncio.sleep(0.02)


async def _lockstep(world: World, seconds: float) -> None:
    task = asyncio.create_task(world.run())
    try:
        await _companion(world, seconds)
    finally:
        task.cancel()


def main(argv: list[str] | None = None) -> None:
    """Run both measurements and print the ratios."""
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seconds", type=float, default=30.0, help="simulated seconds per run")
    ap.add_argument("--physics-hz", type=float, default=400.0, help="physics rate (Hz)")
    args = ap.parse_args(argv)

    w1 = _world(args.physics_hz)
    s0 = w1.t
    wall0, cpu0 = time.perf_counter(), time.process_time()
    run_lockstep(_lockstep(w1, args.seconds))
    wall1, cpu1 = time.perf_counter() - wall0, time.process_time() - cpu0
    sim1 = w1.t - s0

    w2 = _world(args.physics_hz)
    hw2 = sim_hardware(w2, prehomed=True)
    hw2.slider.drive(0.5)
    s0 = w2.t
    wall0, cpu0 = time.perf_counter(), time.process_time()
    w2.advance(args.seconds)
    wall2, cpu2 = time.perf_counter() - wall0, time.process_time() - cpu0
    sim2 = w2.t - s0

    rtf_lock = sim1 / wall1
    print(f"full plant at {args.physics_hz:g} Hz physics, {args.seconds:g} s simulated, "
          f"brush in contact: {w1.arm.in_contact}")
    print(f"{'run':<28}{'sim s':>8}{'wall s':>9}{'sim/wall':>10}{'sim/cpu':>10}")
    print(f"{'lockstep World.run + 50 Hz':<28}{sim1:8.1f}{wall1:9.2f}{rtf_lock:9.1f}x"
          f"{sim1 / cpu1:9.1f}x")
    print(f"{'World.advance (no loop)':<28}{sim2:8.1f}{wall2:9.2f}{sim2 / wall2:9.1f}x"
          f"{sim2 / cpu2:9.1f}x")
    print(f"per physics step: {cpu1 / (sim1 * args.physics_hz) * 1e6:.1f} µs CPU (lockstep), "
          f"{cpu2 / (sim2 * args.physics_hz) * 1e6:.1f} µs CPU (advance)")
    verdict = "OK" if rtf_lock >= REQUIRED else "BELOW"
    print(f"real-time factor (lockstep, wall): {rtf_lock:.1f}x  (required >= {REQUIRED:g}x: "
          f"{verdict})")


if __name__ == "__main__":
    main()
