"""Benchmark: the companion's control loop at 100 Hz for 60 s of real time.

The real :class:`companion.loops.ArmController` (servo set-points along a planned stroke, the
dynamic slider law (25) with the static law (2)+(4) around it, the slider PID, the CSV log row)
ticks on a real-time asyncio loop against the simulated machine (``sim_bridge.sim_hw`` on a
``World``). Printed: CPU time per tick (thread CPU clock, so the simulated physics is not
counted), the loop's utilisation of one core (CPU per tick / period), the period jitter (p50,
p99, max of |period - 10 ms|), and ticks missed.
The budget: under 10 % of one core here, because a Raspberry Pi 3B+ is several times slower.

Where the simulated plant runs (``--plant``): ``loop`` (default, as ``panelsweep sim`` runs it)
steps the physics as a task of the controller's own event loop, so every physics step (and
each ~1.5 ms kinematic sample of the arm, ``ArmPlant._evaluate``) delays a tick that falls due
meanwhile: the jitter then measures the plant as much as the controller. ``thread`` steps it in
a thread of its own at the physics rate on the same clock: closer to the Pi, where the plant is
the real machine and not in the companion's process at all, though the thread still shares
the interpreter lock (a tick that falls due mid-step waits for the interpreter's switch, at
most ``sys.getswitchinterval()``, 5 ms by default; ``--switch-ms`` sets it) and the CPU.
``both`` runs one after the other and prints both. Measured at load 7-8 on this 2-core machine
(``--quick --plant both``, nice 10): p99 7.2 ms in the loop, 9.6 ms in a thread (10.2 ms with
``--switch-ms 0.5``): there the scheduler's wait for a core, not the plant, sets the jitter, and
the thread only adds contention for the interpreter lock.

    /work/venv/bin/python bench/loop.py [--seconds 60] [--rate 100] [--law dynamic] [--quick]
                                        [--plant loop|thread|both] [--switch-ms MS]
"""

from __future__ import annotations

import argparse
import asyncio
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from companion.contracts import (  # noqa: E402
    ArmContext,
    Attitude,
    AttitudeTarget,
    BatterySample,
    HoverSetpoint,
    Phase,
)
from companion.laws import LawSettings, law_choices, make_law  # noqa: E402
from companion.loops import ArmController  # noqa: E402
from companion.summary import ControlLog  # noqa: E402


class _WorldVehicle:
    """The simulated vehicle's state straight from the world (no MAVLink in this bench): a
    :class:`companion.contracts.VehicleState`."""

    in_control = True
    link_ok = True

    def __init__(self, world):
        self.world = world

    def attitude(self) -> Attitude:
        st = self.world.vehicle.state
        return Attitude(float(st.t), float(st.rpy[0]), float(st.rpy[1]), float(st.rpy[2]),
                        float(st.omega_body[1]))

    def attitude_target(self) -> AttitudeTarget | None:
        return None

    def position(self) -> np.ndarray:
        return np.asarray(self.world.vehicle.state.pos_ned, dtype=float)

    def velocity(self) -> np.ndarray:
        return np.asarray(self.world.vehicle.state.vel_ned, dtype=float)

    def position_accuracy(self) -> float | None:
        return None

    def setpoint(self) -> HoverSetpoint | None:
        return None

    def landed(self) -> bool:
        return False

    def battery(self) -> BatterySample:
        st = self.world.vehicle.state
        return BatterySample(float(st.battery_v), float(st.battery_a))

    def battery_remaining(self) -> float | None:
        return None

    def motor_imbalance(self) -> float:
        return float("nan")

    def motor_eta(self) -> float:
        return float("nan")


def _physics_thread(world, stop: threading.Event, max_catchup_s: float = 0.25) -> None:
    """``World.run``'s real-time pacing on a thread of its own (time.monotonic is the event
    loop's clock too): the steps due, then a sleep to the next one; a lag beyond
    ``max_catchup_s`` is dropped, as World.run drops it."""
    world.vehicle.keep_kernel()   # no pause to load the compiled kernel mid-run
    world.running = True
    t0 = time.monotonic() - world.t
    max_burst = max(1, int(max_catchup_s * world.physics_hz))
    try:
        while not stop.is_set():
            t0 += world.step_due(time.monotonic() - t0, max_burst)
            time.sleep(max(0.0, t0 + world.t + world.dt - time.monotonic()))
    finally:
        world.running = False


async def _bench(seconds: float, rate: float, law: str, plant: str = "loop") -> dict:
    from mission.loader import load_mission
    from mission.planner import plan_mission
    from sim_bridge.sim_hw import sim_hardware
    from sim_bridge.world import World

    mission = load_mission(ROOT / "examples" / "rooftop-3.yaml")
    plan = plan_mission(mission)
    strokes = [st for pp in plan.panels if pp.feasible for sg in pp.segments for st in sg.strokes]
    world = World.from_mission(mission)
    hw = sim_hardware(world)
    with tempfile.TemporaryDirectory() as d:
        log = ControlLog(Path(d) / "control.csv")
        arm = ArmController(mission.airframe, hw, _WorldVehicle(world),
                            law=make_law(law, mission.airframe, LawSettings(loop_rate_hz=rate)),
                            rate_hz=rate, log=log, cpu_clock=time.thread_time)
        # over a panel: the dynamic law runs
        arm.set_context(ArmContext(Phase.CLEAN, "R1", "1/7", True))
        stop = threading.Event()
        if plant == "thread":
            th = threading.Thread(target=_physics_thread, args=(world, stop), daemon=True)
            th.start()
            phys = asyncio.create_task(asyncio.sleep(0))
        else:
            phys = asyncio.create_task(world.run())
        await hw.slider.home()
        ctl = asyncio.create_task(arm.run())
        arm.keep_stats = True

        async def strokes_forever():
            i = 0
            while True:
                await arm.follow(strokes[i % len(strokes)])
                i += 1

        motion = asyncio.create_task(strokes_forever())
        t0 = time.perf_counter()
        await asyncio.sleep(seconds)
        wall = time.perf_counter() - t0
        for t in (motion, ctl, phys):
            t.cancel()
        await asyncio.gather(motion, ctl, phys, return_exceptions=True)
        stop.set()
        if plant == "thread":
            th.join(5.0)
        log.close()
        hw.close()
    per = np.asarray(arm.stats.periods)
    cpu = np.asarray(arm.stats.cpu_s)
    dt = 1.0 / rate
    jit = np.abs(per - dt)
    return {"ticks": int(cpu.size), "expected": round(wall * rate), "wall_s": wall,
            "cpu_mean_ms": 1e3 * cpu.mean(), "cpu_p99_ms": 1e3 * np.percentile(cpu, 99),
            "cpu_max_ms": 1e3 * cpu.max(),
            # CPU per tick over the period: on a loaded machine ticks are missed, and CPU over
            # wall time would then understate what the loop needs
            "utilisation_pct": 100 * cpu.mean() * rate,
            "jitter_p50_ms": 1e3 * np.percentile(jit, 50),
            "jitter_p99_ms": 1e3 * np.percentile(jit, 99), "jitter_max_ms": 1e3 * jit.max(),
            "physics_steps": world.steps, "physics_dropped": world.late_steps_dropped}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=60.0)
    ap.add_argument("--rate", type=float, default=100.0)
    ap.add_argument("--law", choices=law_choices(), default="dynamic")
    ap.add_argument("--quick", action="store_true", help="10 s instead of --seconds")
    ap.add_argument("--plant", choices=("loop", "thread", "both"), default="loop",
                    help="where the simulated plant steps: the controller's event loop (default), "
                         "a thread of its own, or both runs one after the other")
    ap.add_argument("--switch-ms", type=float, default=None,
                    help="the interpreter's thread switch interval, ms (default: Python's, 5)")
    a = ap.parse_args(argv)
    if a.quick:
        a.seconds = 10.0
    if a.switch_ms is not None:
        if not a.switch_ms > 0:
            print(f"bench/loop.py: --switch-ms = {a.switch_ms}: must be > 0", file=sys.stderr)
            return 2
        sys.setswitchinterval(a.switch_ms / 1e3)
    ok = True
    for plant in (("loop", "thread") if a.plant == "both" else (a.plant,)):
        r = asyncio.run(_bench(a.seconds, a.rate, a.law, plant))
        where = plant if plant == "loop" else (
            f"thread (switch interval {1e3 * sys.getswitchinterval():.2f} ms)")
        print(f"control loop {a.rate:.0f} Hz, law {a.law}, plant in the {where}, "
              f"{r['wall_s']:.1f} s real time: "
              f"{r['ticks']} ticks of {r['expected']} scheduled; physics {r['physics_steps']} "
              f"steps, {r['physics_dropped']} dropped")
        print(f"  CPU per tick: mean {r['cpu_mean_ms']:.3f} ms, p99 {r['cpu_p99_ms']:.3f} ms, "
              f"max {r['cpu_max_ms']:.3f} ms")
        print(f"  utilisation of one core: {r['utilisation_pct']:.2f} % (budget 10 %; ratio "
              f"{r['utilisation_pct'] / 10:.2f} of the budget)")
        print(f"  period jitter |T - {1e3 / a.rate:.0f} ms|: p50 {r['jitter_p50_ms']:.3f} ms, "
              f"p99 {r['jitter_p99_ms']:.3f} ms, max {r['jitter_max_ms']:.3f} ms")
        ok_cpu = r["utilisation_pct"] < 10.0
        ok_jit = r["jitter_p99_ms"] < 0.1 * 1e3 / a.rate
        print(f"  verdict: CPU {'OK' if ok_cpu else 'OVER'} (< 10 % of a core), p99 jitter "
              f"{'OK' if ok_jit else 'OVER'} (< 10 % of the period)")
        ok = ok and ok_cpu and ok_jit
    return 0 if ok else 1


if __name__ == "__main__":
    raise SystemExit(main())
