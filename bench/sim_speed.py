"""Real-time factor of the lockstep simulation: simulated seconds per wall second (``rtf_wall``)
and per CPU second of this process (``rtf_cpu``), measured side by side in one run:

1. plant: the full plant (vehicle + controller, arm kinematics from mission.cog/kinematics,
   slider motor, brush contact with a panel, sensors) at its physics rate, ``World.run()`` on
   ``sim_bridge.clock.run_lockstep`` with a 50 Hz "companion" task driving the simulated
   hardware (servos swinging, slider P loop, brush on, in contact);
2. advance: the same plant stepped by ``World.advance`` (no event loop), to show the loop's cost;
3. flight: the whole coupled simulation, ``fly --sim`` of the one-panel reference mission
   (``tests/sim_reference.py``): plant, simulated autopilot, MAVLink both ways over loopback
   UDP, the companion's control loop, executor, supervisor and telemetry, logs and plots
   (skipped with ``--quick``).

``--baseline REV`` measures this checkout and a git worktree of REV (e.g. ``e7ba286``, main
before issue 12's second round of speed-ups) with this same script, each in a fresh process,
alternating ``--rounds`` times (default 2) so both see the same mix of load, and prints both
with the ratios; each side keeps its least-CPU round (contention only adds CPU time). On a
machine shared with other work the wall ratio swings with the load while the CPU ratio much
less: ``rtf_cpu`` is the figure to compare; when the load swings within minutes (several
benches of others starting and stopping), ``--paired`` starts both sides at the same moment
in every round so that they share it. Target (issue 12): ``rtf_cpu`` >= 40 for the plant.

    python bench/sim_speed.py [--seconds 30] [--quick] [--json OUT]
                              [--baseline REV [--rounds N] [--paired]]
"""

from __future__ import annotations

import argparse
import asyncio
import json
import math
import os
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]

__all__ = ["main"]

TARGET_RTF_CPU = 40.0


def _world(physics_hz: float) -> Any:
    import numpy as np

    from mission.airframe import load_airframe
    from sim_bridge.contracts import PositionTarget
    from sim_bridge.world import Panel, World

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


async def _companion(world: Any, seconds: float) -> None:
    """50 Hz: swing the arm, hold the slider on a moving set-point, brush on."""
    from sim_bridge.sim_hw import sim_hardware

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


async def _lockstep(world: Any, seconds: float) -> None:
    task = asyncio.create_task(world.run())
    try:
        await _companion(world, seconds)
    finally:
        task.cancel()


def _timed(fn: Any) -> tuple[float, float]:
    wall0, cpu0 = time.perf_counter(), time.process_time()
    fn()
    return time.perf_counter() - wall0, time.process_time() - cpu0


def _row(sim: float, wall: float, cpu: float, **extra: Any) -> dict[str, Any]:
    return {"sim_s": round(sim, 3), "wall_s": round(wall, 3), "cpu_s": round(cpu, 3),
            "rtf_wall": round(sim / wall, 2), "rtf_cpu": round(sim / cpu, 2), **extra}


_AS_FLOWN: dict[str, float] = {}
"""The kernels' switch times as a flight has them (the plant rows switch from the first step)."""


def _kernel_load() -> dict[str, Any] | None:
    """The vehicle's and the arm plant's kernels' fixed cost in this process (importing numba,
    loading their cached machine code or compiling it): the plant rows then run the compiled
    kernels from their first step; the flight row switches after ``COMPILE_AFTER_S`` as every
    flight does, paying this cost inside its own time. None on a tree without the kernel (a
    baseline)."""
    try:
        from sim_bridge import vehicle_kernel as vk
    except ImportError:
        return None
    wall, cpu = _timed(vk.compiled_core)
    compiled = vk.compiled_core() is not None
    vk.COMPILE_AFTER_S = 0.0
    try:
        from sim_bridge import arm_kernel as ak
    except ImportError:
        ak = None
    if ak is not None:
        _AS_FLOWN["arm"] = ak.COMPILE_AFTER_S
        ak.COMPILE_AFTER_S = 0.0
    if compiled and ak is not None:
        # the arm plant's kernel too (it follows the vehicle's switch): numba loads its
        # machine code at the first call, so one call of the servo part with the flight's types
        import numpy as np

        def load_arm() -> None:
            core = ak.compiled_core()
            if core is not None:
                a = np.zeros(ak.A_LEN)
                a[0], a[1] = 1.0, 0.0025
                core(a, np.zeros(ak.C_LEN), np.zeros(ak.S_LEN), np.zeros((1, ak.PANEL_LEN)),
                     np.zeros((1, 4)), np.zeros(vk.X_LEN), np.zeros(vk.P_LEN))

        w2, c2 = _timed(load_arm)
        wall, cpu = wall + w2, cpu + c2
    return {"compiled": compiled, "load_wall_s": round(wall, 3), "load_cpu_s": round(cpu, 3)}


def measure(seconds: float, physics_hz: float, flight: bool) -> dict[str, Any]:
    """Run the measurements; returns {"plant": row, "advance": row, ["flight": row]}."""
    from sim_bridge.clock import run_lockstep
    from sim_bridge.sim_hw import sim_hardware

    out: dict[str, Any] = {}
    kernel = _kernel_load()
    if kernel is not None:
        out["kernel"] = kernel
    w1 = _world(physics_hz)
    s0 = w1.t
    wall, cpu = _timed(lambda: run_lockstep(_lockstep(w1, seconds)))
    out["plant"] = _row(w1.t - s0, wall, cpu, in_contact=bool(w1.arm.in_contact),
                        us_cpu_per_step=round(cpu / ((w1.t - s0) * physics_hz) * 1e6, 1))

    w2 = _world(physics_hz)
    sim_hardware(w2, prehomed=True).slider.drive(0.5)
    s0 = w2.t
    wall, cpu = _timed(lambda: w2.advance(seconds))
    out["advance"] = _row(w2.t - s0, wall, cpu,
                          us_cpu_per_step=round(cpu / ((w2.t - s0) * physics_hz) * 1e6, 1))

    if flight:
        sys.path.insert(0, str(ROOT / "tests"))
        from sim_reference import MISSION  # the mission text of this checkout's tests

        from companion.cli.fly import FlyConfig, fly_mission

        try:
            from sim_bridge import vehicle_kernel as vk

            vk.COMPILE_AFTER_S = 30.0   # the flight as flown (this process has the kernel
        except ImportError:             # loaded already: its load is in the kernel row)
            pass
        if "arm" in _AS_FLOWN:
            from sim_bridge import arm_kernel as ak

            ak.COMPILE_AFTER_S = _AS_FLOWN["arm"]
        with tempfile.TemporaryDirectory() as d:
            m = Path(d) / "reference.yaml"
            m.write_text(MISSION)
            cfg = FlyConfig(mission=str(m), sim=True, quiet=True, takeoff_alt=2.0, seed=0,
                            flight_dir=str(Path(d) / "f"))
            res: dict[str, Any] = {}
            wall, cpu = _timed(lambda: res.update(fly_mission(cfg, progress=False)))
        out["flight"] = _row(float(res["sim_time_s"]), wall, cpu,
                             cleaned_fraction=res["panels"][0]["cleaned_fraction"])
    return out


def _start_tree(tree: Path, argv: list[str], out: Path) -> subprocess.Popen[bytes]:
    """This script started with ``tree``'s sim_bridge, companion and mission in a fresh
    process, writing its --json output to ``out``."""
    env = dict(os.environ, PYTHONPATH=str(tree))
    return subprocess.Popen([sys.executable, __file__, *argv, "--json", str(out)], cwd=tree,
                            env=env, stdout=subprocess.DEVNULL)


def _finish(proc: subprocess.Popen[bytes], out: Path) -> dict[str, Any]:
    if proc.wait() != 0:
        raise subprocess.CalledProcessError(proc.returncode, proc.args)
    return json.loads(out.read_text())


def _run_tree(tree: Path, argv: list[str], out: Path) -> dict[str, Any]:
    """This script run with ``tree``'s sim_bridge, companion and mission in a fresh process;
    returns its --json output."""
    return _finish(_start_tree(tree, argv, out), out)


def _best(rounds: list[dict[str, Any]]) -> dict[str, Any]:
    """Per run, the round with the least CPU time (the least disturbed by other work on a shared
    machine: contention only ever adds CPU time), with every round's rtf_cpu alongside."""
    best = dict(rounds[0])
    runs: dict[str, Any] = {}
    for k in rounds[0]["runs"]:
        rows = [r["runs"][k] for r in rounds]
        if k == "kernel":
            runs[k] = min(rows, key=lambda r: r["load_cpu_s"])
            continue
        runs[k] = {**min(rows, key=lambda r: r["cpu_s"]),
                   "rtf_cpu_rounds": [r["rtf_cpu"] for r in rows]}
    best["runs"] = runs
    best["rounds"] = len(rounds)
    return best


def _side_by_side(rev: str, argv: list[str], rounds: int, paired: bool = False
                  ) -> tuple[dict[str, Any], dict[str, Any]]:
    """This checkout and a detached git worktree of ``rev``, each measured in fresh processes,
    alternating (this, rev, this, rev, ...) ``rounds`` times so that both sides see the same
    mix of load, or with ``paired`` both started at the same moment in every round (on a
    machine whose load swings within minutes, the only way both see the same load); returns
    (this, rev), each the best of its rounds (:func:`_best`)."""
    with tempfile.TemporaryDirectory() as d:
        wt = Path(d) / "baseline"
        subprocess.run(["git", "-C", str(ROOT), "worktree", "add", "--detach", str(wt), rev],
                       check=True, capture_output=True)
        try:
            now, base = [], []
            for i in range(rounds):
                o_now, o_base = Path(d) / f"now{i}.json", Path(d) / f"base{i}.json"
                if paired:
                    p_now, p_base = _start_tree(ROOT, argv, o_now), _start_tree(wt, argv, o_base)
                    now.append(_finish(p_now, o_now))
                    base.append(_finish(p_base, o_base))
                else:
                    now.append(_run_tree(ROOT, argv, o_now))
                    base.append(_run_tree(wt, argv, o_base))
            return _best(now), _best(base)
        finally:
            subprocess.run(["git", "-C", str(ROOT), "worktree", "remove", "--force", str(wt)],
                           check=False, capture_output=True)


def _print(now: dict[str, Any], base: dict[str, Any] | None, label: str) -> None:
    print(f"{'run':<10}{'sim s':>8}{'wall s':>9}{'cpu s':>8}{'rtf_wall':>10}{'rtf_cpu':>9}"
          + (f"  | {label:>9}{'rtf_wall':>10}{'rtf_cpu':>9} | {'ratio cpu':>10}{'wall':>7}"
             if base else ""))
    for k, r in now["runs"].items():
        if k == "kernel":
            continue
        line = (f"{k:<10}{r['sim_s']:8.1f}{r['wall_s']:9.2f}{r['cpu_s']:8.2f}"
                f"{r['rtf_wall']:9.1f}x{r['rtf_cpu']:8.1f}x")
        if base and k in base["runs"]:
            b = base["runs"][k]
            line += (f"  | {b['cpu_s']:7.2f} s{b['rtf_wall']:9.1f}x{b['rtf_cpu']:8.1f}x | "
                     f"{r['rtf_cpu'] / b['rtf_cpu']:9.2f}x{r['rtf_wall'] / b['rtf_wall']:6.2f}x")
        print(line)
    if base:
        how = "paired (both started together)" if now.get("paired") else "alternating"
        print(f"each side the least-CPU of {now.get('rounds', 1)} {how} rounds in fresh "
              f"processes (rtf_cpu per round: now "
              + ", ".join(f"{k} {r.get('rtf_cpu_rounds')}" for k, r in now["runs"].items()
                          if k != "kernel")
              + f"; {label} "
              + ", ".join(f"{k} {r.get('rtf_cpu_rounds')}" for k, r in base["runs"].items()
                          if k != "kernel")
              + ")")
    kr = now["runs"].get("kernel")
    if kr:
        print(f"vehicle and arm kernels: {'numba-compiled' if kr['compiled'] else 'plain Python'}; "
              f"their fixed cost (import numba, load or compile the machine code) "
              f"{kr['load_cpu_s']:.2f} s CPU in this process, not in the plant rows")
    p = now["runs"]["plant"]
    print(f"per physics step: {p['us_cpu_per_step']:.1f} µs CPU (plant, lockstep), "
          f"{now['runs']['advance']['us_cpu_per_step']:.1f} µs (advance); brush in contact: "
          f"{p['in_contact']}")
    verdict = "OK" if p["rtf_cpu"] >= TARGET_RTF_CPU else "BELOW"
    print(f"plant rtf_cpu {p['rtf_cpu']:.1f}x (target >= {TARGET_RTF_CPU:g}x: {verdict}); "
          f"machine: {now['machine']}; load average {now.get('load_average')}")


def main(argv: list[str] | None = None) -> None:
    """Run the measurements, print them (and the baseline's, with ratios), write --json."""
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seconds", type=float, default=30.0, help="simulated seconds per plant run")
    ap.add_argument("--physics-hz", type=float, default=400.0, help="physics rate (Hz)")
    ap.add_argument("--quick", action="store_true",
                    help="5 simulated seconds per plant run, no flight")
    ap.add_argument("--json", metavar="OUT", help="also write the results as JSON")
    ap.add_argument("--baseline", metavar="REV",
                    help="also measure git revision REV (a worktree) and print the ratios")
    ap.add_argument("--rounds", type=int, default=2,
                    help="with --baseline: alternate this checkout and REV this many times, "
                         "each in a fresh process, and keep each side's least-CPU round")
    ap.add_argument("--paired", action="store_true",
                    help="with --baseline: start both sides at the same moment in every round "
                         "instead of one after the other (a machine whose load swings)")
    args = ap.parse_args(argv)
    seconds = 5.0 if args.quick else args.seconds

    machine = (f"{platform.machine()}, {os.cpu_count()} CPUs, {platform.processor() or ''}"
               f" Python {platform.python_version()}".replace(",  ", ", "))
    base = None
    if args.baseline:
        fwd = ["--seconds", str(seconds), "--physics-hz", str(args.physics_hz)]
        if args.quick:
            fwd.append("--quick")
        res, base = _side_by_side(args.baseline, fwd, max(1, args.rounds), args.paired)
        res["paired"] = args.paired
        res["baseline"] = {"rev": args.baseline, **base}
    else:
        res = {"machine": machine, "physics_hz": args.physics_hz,
               "runs": measure(seconds, args.physics_hz, flight=not args.quick)}
    res["load_average"] = [round(v, 2) for v in os.getloadavg()]
    _print(res, base, args.baseline or "")
    if args.json:
        Path(args.json).write_text(json.dumps(res, indent=1) + "\n")


if __name__ == "__main__":
    main()
