"""Benchmark: the same mission flown with the slider law off, static (2)+(4)+(2c) and dynamic (25).

Each run is a full ``panelsweep fly --sim`` flight (lockstep simulator, same seed, same wind).
The compensation metrics are defined once in companion/sim_metrics.py, the same for every law,
on the simulator's truth: pitch error e = pitch - the pitch the autopilot is asked to hold
(its lean-angle target), and motor imbalance eta = sum x_i f_i / (R sum f_i), the front-rear
rotor thrust differential (signed; RMS and mean printed), each *while brushing* (brush normal
force > 0) and *free* (at a panel, no contact for 3 s before and 0.5 s after). Also printed:
the summary's old metrics (absolute pitch by phase; (max-min)/mean PWM), max CoG shift (% of
L_x*), energy, cleaning time, cleaned fraction, panels cleaned; then the ratios of every law to
off and to static. The laws are the registry's (companion/laws.py): every registered one, or
those given with ``--law``.

The default mission is the one-panel test mission (``tests/sim_reference.py``: 0.30 x 0.25 m,
five strokes); ``--quick`` narrows its panel to 0.1 m (two strokes); the laws fly in parallel
processes (``--jobs``, default one per core). The rooftop demo (three panels, 54 strokes, about
half an hour simulated per law) is ``bench/compensation.py examples/rooftop-3.yaml``.

    /work/venv/bin/python bench/compensation.py [MISSION.yaml] [--quick] [--jobs N]
                                                [--wind N E D] [--json OUT]
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from companion.cli.fly import FlyConfig, fly_mission  # noqa: E402
from companion.laws import law_names  # noqa: E402
from companion.sim_metrics import TruthRecorder, compensation_metrics  # noqa: E402
from companion.summary import read_control_csv  # noqa: E402

#: every registered law, the baselines first: off, then static (the ratios are against them)
LAWS = tuple(sorted(law_names(), key=lambda n: (n != "off", n != "static", n)))
METRICS = (("rms_pitch_err_brushing_deg", "RMS pitch-target err, brushing (deg)"),
           ("rms_pitch_err_free_deg", "RMS pitch-target err, free (deg)"),
           ("motor_imbalance_brushing_rms", "RMS rotor pitch diff eta, brushing"),
           ("motor_imbalance_free_rms", "RMS rotor pitch diff eta, free"),
           ("motor_imbalance_brushing_mean", "mean eta (signed), brushing"),
           ("motor_imbalance_free_mean", "mean eta (signed), free"),
           ("old_rms_pitch_err_deg", "old: RMS |pitch| phase=clean (deg)"),
           ("old_rms_pitch_err_free_deg", "old: RMS |pitch| approach/settle/retr"),
           ("old_motor_imbalance_free_rms", "old: (max-min)/mean PWM, free phases"),
           ("old_motor_imbalance_brushing_rms", "old: (max-min)/mean PWM, clean"),
           ("max_cog_shift_pct", "max CoG shift (% L_x*)"),
           ("clean_energy_j", "energy while cleaning (J)"),
           ("sim_energy_j", "flight energy, sim (J)"),
           ("cleaning_time_s", "cleaning time (s)"),
           ("mean_cleaned_pct", "mean cleaned (%)"),
           ("panels_cleaned", "panels cleaned"))


def run(mission: str, law: str, wind: tuple[float, float, float] | None, seed: int) -> dict:
    rec = TruthRecorder()
    with tempfile.TemporaryDirectory() as d:
        cfg = FlyConfig(mission=mission, sim=True, law=law, takeoff_alt=3.0, quiet=True,
                        flight_dir=str(Path(d) / law), seed=seed, wind_ned=wind)
        t0, c0 = time.perf_counter(), time.process_time()
        s = fly_mission(cfg, progress=False, world_hook=rec)
        wall, cpu = time.perf_counter() - t0, time.process_time() - c0
        log = read_control_csv(Path(d) / law / "control.csv")
    m = compensation_metrics(rec.arrays(), rec.rotor_x, rec.arm_m, log["t"], log["panel"],
                             log["phase"])
    panels = s["panels"]
    return {
        **m,
        "old_rms_pitch_err_deg": s["rms_pitch_err_deg"],
        "old_rms_pitch_err_free_deg": s["rms_pitch_err_free_deg"],
        "old_motor_imbalance_free_rms": s["motor_imbalance_free_rms"],
        "old_motor_imbalance_brushing_rms": s["motor_imbalance_brushing_rms"],
        "max_cog_shift_pct": s["max_cog_shift_pct"],
        "clean_energy_j": sum(p["energy_j"] for p in panels),
        "sim_energy_j": s.get("sim_energy_j") or 0.0,
        "cleaning_time_s": s["cleaning_time_s"],
        "mean_cleaned_pct": 100 * sum(p["cleaned_fraction"] for p in panels) / max(1, len(panels)),
        "panels_cleaned": s["panels_cleaned"],
        "wall_s": wall,
        "cpu_s": cpu,
        "sim_time_s": s.get("sim_time_s"),
    }


def _default_mission(d: Path, quick: bool) -> str:
    """The tests' one-panel reference mission (0.1 m wide, two strokes, with ``quick``)."""
    sys.path.insert(0, str(ROOT / "tests"))
    from sim_reference import MISSION

    text = MISSION.replace("width_m: 0.3", "width_m: 0.1") if quick else MISSION
    p = d / ("tiny-2-strokes.yaml" if quick else "tiny.yaml")
    p.write_text(text)
    return str(p)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("mission", nargs="?", default=None,
                    help="mission file (default: the one-panel test mission)")
    ap.add_argument("--quick", action="store_true",
                    help="the default mission's panel narrowed to 0.1 m (two strokes)")
    ap.add_argument("--jobs", type=int, default=min(len(LAWS), os.cpu_count() or 1),
                    help="laws flown at once, one process each (default: one per core)")
    ap.add_argument("--wind", nargs=3, type=float, metavar=("N", "E", "D"), default=None,
                    help="mean wind, m/s NED (default calm)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--json", default=None, help="also write the numbers here")
    ap.add_argument("--law", action="append", choices=LAWS, default=None,
                    help="fly only this law (repeatable; default: every registered law)")
    a = ap.parse_args(argv)
    wind = tuple(a.wind) if a.wind else None
    laws = tuple(n for n in LAWS if a.law is None or n in a.law)
    res = {}
    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory() as d:
        mission = a.mission or _default_mission(Path(d), a.quick)
        with ProcessPoolExecutor(max_workers=max(1, a.jobs)) as pool:
            futs = {law: pool.submit(run, mission, law, wind, a.seed) for law in laws}
            for law in laws:
                res[law] = r = futs[law].result()
                print(f"  flew law={law:8s} {r['sim_time_s']:.0f} s simulated in "
                      f"{r['wall_s']:.1f} s wall, {r['cpu_s']:.1f} s CPU, "
                      f"{r['panels_cleaned']} panels cleaned", flush=True)
    name = Path(a.mission).name if a.mission else ("one-panel test mission, two strokes"
                                                   if a.quick else "one-panel test mission")
    print(f"\ncompensation benchmark: {name}, seed {a.seed}, wind {wind or 'calm'}; "
          f"{time.perf_counter() - t0:.0f} s wall for the {len(laws)} flights ({a.jobs} at once)")
    # each law against the baselines flown: off, then static
    pairs = [(n, base) for base in ("off", "static") if base in laws
             for n in laws if n not in ("off", base)]
    head = f"{'metric':40s}" + "".join(f"{law:>12s}" for law in laws) + \
        "".join(f"{n[:4] + '/' + b:>14s}" for n, b in pairs)
    print(head)
    print("-" * len(head))

    def ratio(a_: float, b_: float) -> str:
        return f"{a_ / b_:.3f}" if b_ else "n/a"
    for key, label in METRICS:
        print(f"{label:40s}" + "".join(f"{res[law][key]:12.4g}" for law in laws)
              + "".join(f"{ratio(res[n][key], res[b][key]):>14s}" for n, b in pairs))
    if a.json:
        Path(a.json).write_text(json.dumps(res, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
